"""``python -m sgreward.cli``: the command line (:func:`sgreward.cli.main`)."""

import sys

from sgreward.cli import main

sys.exit(main())
