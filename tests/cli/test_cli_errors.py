"""The CLI's errors: exit 2 and one line naming what the user typed."""

from __future__ import annotations

import pytest

from _support.cli_files import one_line as _one_line
from _support.cli_files import write_sweep as _write
from sgreward.cli import main


def test_errors_name_the_option_the_user_typed(tmp_path, capsys):
    log = tmp_path / "log.csv"
    log.write_text("a,b\n1,2\n2,3\n")
    status = main(
        ["calibrate", str(log), "--inputs-per-action", "0", "--out", str(tmp_path / "c.toml")]
    )
    assert status == 2
    err = capsys.readouterr().err
    assert "--inputs-per-action must be an integer >= 1, got 0" in err
    assert "inputs_per_action" not in err


@pytest.mark.parametrize(
    ("content", "message"),
    [
        (b"gamma_e = 0.02\n# caf\xe9\n", "line 2, column 6: byte 0xe9 is not UTF-8"),
        (
            b'[integration]\nmethod = ["logarithmic"]\n[[sensor]]\nname = "a"\nmin = 0.0\n'
            b"max = 1.0\n",
            "method must be one of",
        ),
        (b"x = " + b"[" * 100_000, "nested too deeply"),  # past mypy's limit of 2**14 too
    ],
)
def test_bad_config_files_exit_2_with_a_message(tmp_path, capsys, content, message):
    bad = tmp_path / "bad.toml"
    bad.write_bytes(content)
    out = tmp_path / "never"
    status = main(["reproduce", "--trials", "1", "--config", str(bad), "--out", str(out)])
    assert status == 2
    assert message in capsys.readouterr().err
    assert not out.exists()


def test_reproduce_seeds_are_bounded_in_one_line(tmp_path, capsys):
    """Old code: --seeds 1000000000 allocated 3 GB in 11 s."""
    out = tmp_path / "out"
    with pytest.raises(SystemExit) as info:
        main(["reproduce", "--seeds", "1000000000", "--out", str(out)])
    assert info.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 2, err
    assert "--seeds: must be in [1, 1000]" in err[0]
    assert "use a sweep for more" in err[0]
    assert "--help" in err[1]
    assert not out.exists()
    for bad in (["--trials", "0"], ["--jobs", "0"], ["--trials", "10000000"]):
        with pytest.raises(SystemExit):
            main(["reproduce", *bad, "--out", str(out)])
        assert len(capsys.readouterr().err.strip().splitlines()) == 2


# ------------------------------------------------------------------ messages
@pytest.mark.parametrize(
    "argv",
    [["BAD"], ["sweep"], ["reproduce", "--jobs", "x"], ["evaluate", "x.csv"], ["--nope"]],
)
def test_argument_errors_are_two_lines(argv, capsys):
    """Old code: 6-8 lines of usage before the error."""
    with pytest.raises(SystemExit) as info:
        main(argv)
    assert info.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 2, err
    assert ": error: " in err[0]
    assert err[1].endswith("--help')")


def test_an_unreachable_scheduler_is_one_line_and_no_debris(tmp_path, monkeypatch, capsys):
    """Old code: a traceback after 30 s; sweep.json and tasks/ were left behind."""
    pytest.importorskip("dask.distributed")
    import sgreward.sweep.run as run_module

    monkeypatch.setattr(run_module, "SCHEDULER_TIMEOUT", 2.0)
    sweep = _write(tmp_path)
    out = tmp_path / "out"
    argv = ["sweep", str(sweep), "--out", str(out), "--scheduler", "tcp://127.0.0.1:9"]
    assert main([*argv, "--no-progress"]) == 2
    line = _one_line(capsys.readouterr().err)
    assert "--scheduler tcp://127.0.0.1:9: cannot connect within 2 s" in line
    assert not out.exists()
    # a folder that existed keeps what it had and gains nothing
    out.mkdir()
    assert main([*argv, "--no-progress"]) == 2
    assert list(out.iterdir()) == []
