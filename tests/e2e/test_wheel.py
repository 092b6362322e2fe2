"""The built wheel, installed (not editable) into a fresh venv, runs as a user would run it.

``python -m build`` makes the wheel and the sdist; the wheel goes into a new venv without
its dependencies (they are this environment's, on ``PYTHONPATH``: no download). The
README's generator block, ``sgreward --version`` and a short ``sgreward reproduce`` run
there with the venv's site-packages mounted read-only (a private mount namespace,
``unshare``), so numba's cache must go to the user's cache folder, never beside the
package.
"""

from __future__ import annotations

import os
import re
import shutil
import subprocess
import sys
import sysconfig
import tomllib
from pathlib import Path

import pytest

from _support import ROOT

READ_ONLY = 'mount --bind "$0" "$0" && mount -o remount,bind,ro "$0" && exec "$@"'


def _run(args: list[str], **kwargs: object) -> subprocess.CompletedProcess[str]:
    return subprocess.run(args, capture_output=True, text=True, check=True, **kwargs)  # type: ignore[call-overload,no-any-return]


def test_the_wheel_installs_and_runs_read_only(tmp_path: Path) -> None:
    pytest.importorskip("build")
    if shutil.which("unshare") is None or os.geteuid() != 0:
        pytest.skip("needs root and unshare to mount site-packages read-only")
    dist = tmp_path / "dist"
    _run([sys.executable, "-m", "build", "--no-isolation", "--outdir", str(dist), str(ROOT)])
    version = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["version"]
    wheel = dist / f"sgreward-{version}-py3-none-any.whl"
    assert wheel.is_file()
    assert (dist / f"sgreward-{version}.tar.gz").is_file()
    venv = tmp_path / "venv"
    _run([sys.executable, "-m", "venv", str(venv)])
    _run([str(venv / "bin" / "python"), "-m", "pip", "install", "-q", "--no-deps", str(wheel)])
    home, work = tmp_path / "home", tmp_path / "work"
    home.mkdir()
    work.mkdir()
    site = _run(
        [
            str(venv / "bin" / "python"),
            "-c",
            "import sysconfig; print(sysconfig.get_paths()['purelib'])",
        ]
    ).stdout.strip()
    env = {
        "PATH": f"{venv / 'bin'}:/usr/bin:/bin",
        "HOME": str(home),
        "PYTHONPATH": sysconfig.get_paths()["purelib"],  # this environment's dependencies
    }

    def run(*args: str) -> str:
        command = ["unshare", "--mount", "sh", "-c", READ_ONLY, site, *args]
        return subprocess.run(
            command, capture_output=True, text=True, check=True, env=env, cwd=work
        ).stdout

    python = str(venv / "bin" / "python")
    where = run(python, "-c", "import sgreward; print(sgreward.__file__, sgreward.__version__)")
    assert where.split()[0].startswith(str(venv)), where  # the wheel's copy, not the checkout
    assert where.split()[1] == version
    readme = (ROOT / "README.md").read_text()
    blocks = re.findall(r"```python\n(.*?)```", readme, flags=re.S)
    quick = "import numpy as np\nimport sgreward\nrng = np.random.default_rng(0)\n" + blocks[1]
    run(python, "-c", quick + "\nassert result.active.tolist() == [False, True, False]\n")
    assert run(str(venv / "bin" / "sgreward"), "--version").strip() == f"sgreward {version}"
    run(str(venv / "bin" / "sgreward"), "reproduce", "--seeds", "1", "--trials", "20",
        "--probes", "2", "--jobs", "1", "--out", str(work / "out"))  # fmt: skip
    assert (work / "out" / "summary.json").is_file()
    package = Path(where.split()[0]).parent
    assert not list(package.rglob("*.nbi")), "numba cached beside the read-only package"
    with pytest.raises(subprocess.CalledProcessError):  # the mount is read-only indeed
        run("touch", str(package / "written"))
    assert list((home / ".cache").rglob("*.nbi")), "numba did not cache in the user's folder"
    shutil.rmtree(venv)
