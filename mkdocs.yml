site_name: sgreward
site_description: >-
  Self-Generation of Reward (SGR) from sensor evaluations, with the logarithmic
  integration of Ono, Kurashige et al. (2023)
docs_dir: docs
site_dir: site
strict: true

nav:
  - Home: index.md
  - The method: method.md
  - Using SGR: using.md
  - Calibration: calibration.md
  - Calibrating a real robot: robot-logs.md
  - The SensorAnt: ant.md
  - Sweeps and searches: sweeps.md
  - Reproducing the paper: reproducing.md
  - Performance: performance.md
  - The input contract: contract.md
  - Architecture: architecture.md
  - API reference: api.md

theme:
  name: material
  features:
    - navigation.sections
    - navigation.top
    - content.code.copy
    - search.highlight

validation:
  omitted_files: warn
  absolute_links: warn
  unrecognized_links: warn
  anchors: warn

markdown_extensions:
  - admonition
  - attr_list
  - md_in_html
  - tables
  - toc:
      permalink: true
  - pymdownx.highlight
  - pymdownx.superfences
  - pymdownx.inlinehilite

plugins:
  - search
  - mkdocstrings:
      default_handler: python
      handlers:
        python:
          paths: [src]
          options:
            docstring_style: google
            show_root_heading: true
            show_root_full_path: true
            show_source: false
            show_signature_annotations: true
            separate_signature: true
            members_order: source
            filters: public
            heading_level: 3
