"""sgreward calibrate on the command line."""

from __future__ import annotations

from sgreward.cli import main


def test_calibrate_takes_a_time_column_as_time_as_evaluate_does(tmp_path, capsys):
    import numpy as np

    rng = np.random.default_rng(0)
    rows = ["time,vibration"] + [
        f"{0.02 * k:.2f},{2 + 0.5 * rng.uniform(-1, 1):.4f}" for k in range(4000)
    ]
    log = tmp_path / "log.csv"
    log.write_text("\n".join(rows) + "\n")
    out = tmp_path / "cal.toml"
    args = ["calibrate", str(log), "--inputs-per-action", "20", "--out", str(out)]
    assert main([*args, "--range", "vibration=0:10"]) == 0
    err = capsys.readouterr().err
    assert "column 'time' taken as time" in err
    phases = [line for line in err.splitlines() if "1 sensors, 200 actions:" in line]
    assert len(phases) >= 3  # one line per finished phase of the calibration
    assert phases[-1].endswith("false-alarm rates measured on the log")
    text = out.read_text()
    assert 'name = "vibration"' in text
    assert 'name = "time"' not in text
