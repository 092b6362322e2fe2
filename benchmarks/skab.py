"""SGR on the Skoltech Anomaly Benchmark (SKAB v0.9), with the leaderboard's protocol.

SKAB (Katser and Kozitsin, 2020; GPL-3.0, never copied here: point ``--data`` at a
checkout of github.com/waico/SKAB, its ``data/`` folder, or a copy of it) is a water
circulation testbed: 34 experiments with one labelled collective anomaly each
(``valve1/``, ``valve2/``, ``other/``) and a run of normal operation
(``anomaly-free/anomaly-free.csv``); 8 sensors, one row per second.

The protocol (the repository's outlier-detection leaderboard): the first 400 rows of each
file are its training part, the rest its test part; a detector fitted on a file's
training part flags test points; FAR = FP / (FP + TN) and MAR = FN / (FN + TP) are pooled
over all 34 files' test points (in %), F1 = 2 TP / (2 TP + FP + FN). Two leaderboard rows
are computed again here as a check of the protocol: Isolation Forest (scikit-learn's,
contamination 0.0005, random_state 0, a rolling median of 3 points) and Hotelling's
T-squared (standardized training rows, the F-distribution's upper control limit at
0.999, the statistic's rolling median of 5 points, flagged beyond twice the limit).

SGR (:func:`sgr_flags`): each file's training rows are cut into actions of ``rows`` rows and
calibrated (:func:`sgreward.calibration.fit_calibration`, the linear AR predictor,
``directions="auto"``) at the setting's requested false-alarm rate; the generator as it
stands after them (:attr:`~sgreward.calibration.fit.Calibration.generator`) evaluates the
test rows action by action, and a test point is flagged when its action indicates danger.

Every setting tried is reported. The benchmark's rule (:func:`choose`) picks one from
anomaly-free.csv alone, never from labels: each setting is calibrated on that file's first
400 rows and evaluated on the rest (all normal); among the settings whose FAR there is at
most twice their requested rate, the most sensitive (largest rate, then shortest action)
is chosen, else the one with the lowest FAR there. Per setting the JSON also holds the rate
the calibration stated before evaluating (``stated_rate``: the worst of the time blocks of
the training rows held out in turn, :mod:`sgreward.calibration._blocks`, averaged over the
files; ``stated_mean``: the blocks' mean), in %, and whether the realized FAR came within 2x
of it.

Usage: ``python benchmarks/skab.py --data DIR --out OUT [--files N] [--settings NAME ...]
[--figure docs/images/skab.png]``; writes ``OUT/skab.json``, ``OUT/skab_files.csv`` (a row
per setting and file: its FAR, stated rate and seconds) and the FAR-against-MAR figure.
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np
from scipy import stats

ROOT = Path(__file__).resolve().parent.parent
#: The training part of every file (the leaderboard's split).
TRAIN_ROWS = 400
#: The 8 sensor columns of every SKAB file.
SENSORS = (
    "Accelerometer1RMS",
    "Accelerometer2RMS",
    "Current",
    "Pressure",
    "Temperature",
    "Thermocouple",
    "Voltage",
    "Volume Flow RateRMS",
)
#: The leaderboard (SKAB's README, outlier detection): algorithm -> (FAR %, MAR %, F1).
LEADERBOARD = {
    "Conv-AE": (13.55, 28.02, 0.78),
    "MSET": (39.73, 14.13, 0.78),
    "T-squared+Q (PCA)": (26.62, 24.92, 0.76),
    "LSTM-AE": (29.96, 25.92, 0.74),
    "T-squared": (19.21, 42.60, 0.66),
    "LSTM-VAE": (9.13, 55.03, 0.56),
    "Vanilla LSTM": (12.54, 59.53, 0.54),
    "Vanilla AE": (2.59, 75.15, 0.39),
    "MSCRED": (49.94, 69.88, 0.36),
    "Isolation forest": (2.56, 82.89, 0.29),
}


# ------------------------------------------------------------------------ data
@dataclass(frozen=True)
class SkabFile:
    """One SKAB experiment: its sensors (rows x 8) and its anomaly labels (0/1)."""

    name: str
    x: np.ndarray
    y: np.ndarray

    @property
    def train(self) -> np.ndarray:
        return self.x[:TRAIN_ROWS]

    @property
    def test(self) -> np.ndarray:
        return self.x[TRAIN_ROWS:]

    @property
    def labels(self) -> np.ndarray:
        return self.y[TRAIN_ROWS:]


def read_skab(path: Path, labelled: bool = True) -> SkabFile:
    """A SKAB file (``;``-separated, a header naming :data:`SENSORS` and ``anomaly``).

    ``labelled=False``: anomaly-free.csv, which has no ``anomaly`` column (all 0).

    Raises:
        SystemExit: If a column is missing or a cell is not a number (file and line named).
    """
    with path.open(newline="") as fh:
        reader = csv.reader(fh, delimiter=";")
        header = [h.strip() for h in next(reader)]
        missing = [c for c in (*SENSORS, *(["anomaly"] if labelled else [])) if c not in header]
        if missing:
            sys.exit(f"{path}:1: columns {missing} missing; is this a SKAB file?")
        cols = [header.index(c) for c in SENSORS]
        label = header.index("anomaly") if labelled else None
        rows, labels = [], []
        for line, row in enumerate(reader, start=2):
            try:
                rows.append([float(row[j]) for j in cols])
                labels.append(0 if label is None else int(float(row[label])))
            except (ValueError, IndexError):
                sys.exit(f"{path}:{line}: not a row of numbers: {row!r}")
    return SkabFile(path.stem, np.array(rows), np.array(labels))


def skab_files(data: Path) -> tuple[list[SkabFile], SkabFile]:
    """The 34 experiments (valve1, valve2, other; sorted by number) and anomaly-free.csv.

    ``data`` is the folder holding them, or a checkout of the repository (``data/`` in it).
    """
    if not (data / "valve1").is_dir() and (data / "data" / "valve1").is_dir():
        data = data / "data"
    files = []
    for folder in ("valve1", "valve2", "other"):
        paths = sorted((data / folder).glob("*.csv"), key=lambda p: int(p.stem))
        for path in paths:
            f = read_skab(path)
            files.append(SkabFile(f"{folder}/{path.stem}", f.x, f.y))
    free = data / "anomaly-free" / "anomaly-free.csv"
    if not files or not free.is_file():
        sys.exit(f"{data}: no SKAB files (valve1/*.csv ... anomaly-free/anomaly-free.csv)")
    return files, read_skab(free, labelled=False)


# --------------------------------------------------------------------- scoring
def pointwise(true: Sequence[np.ndarray], pred: Sequence[np.ndarray]) -> dict[str, float]:
    """FAR, MAR (%) and F1 of 0/1 flags against 0/1 labels, pooled over the files."""
    tp = fp = fn = tn = 0
    for t, p in zip(true, pred, strict=True):
        t, p = np.asarray(t, dtype=bool), np.asarray(p, dtype=bool)
        if t.shape != p.shape:
            raise ValueError(f"labels {t.shape} and flags {p.shape} differ in length")
        tp += int(np.sum(t & p))
        fp += int(np.sum(~t & p))
        fn += int(np.sum(t & ~p))
        tn += int(np.sum(~t & ~p))
    return {
        "far": 100.0 * fp / max(fp + tn, 1),
        "mar": 100.0 * fn / max(fn + tp, 1),
        "f1": 2.0 * tp / max(2 * tp + fp + fn, 1),
    }


def rolling_median(x: np.ndarray, window: int) -> np.ndarray:
    """The trailing median over ``window`` points; NaN for the first ``window - 1``."""
    out = np.full(x.shape[0], np.nan)
    if x.shape[0] >= window:
        windows = np.lib.stride_tricks.sliding_window_view(x, window)
        out[window - 1 :] = np.median(windows, axis=1)
    return out


# ------------------------------------------------------------------- baselines
def isolation_forest(train: np.ndarray, test: np.ndarray) -> np.ndarray:
    """The leaderboard's Isolation Forest: flags after a rolling median of 3 points."""
    from sklearn.ensemble import IsolationForest

    model = IsolationForest(random_state=0, contamination=0.0005).fit(train)
    votes = -model.predict(test).astype(float)  # 1 anomalous, -1 normal
    smooth = np.nan_to_num(rolling_median(votes, 3), nan=0.0)
    return np.asarray(smooth > 0, dtype=int)


def t_squared(train: np.ndarray, test: np.ndarray) -> np.ndarray:
    """Hotelling's T-squared on standardized rows, flagged beyond twice its control limit.

    The limit for ``m`` variables and ``n`` training rows: ``m (n - 1)(n + 1) / (n (n - m))``
    times the F(m, n - m) quantile at 0.999, read off a grid of 10,000 points on [0, 15] as
    the leaderboard reads it; the statistic is smoothed by a rolling median of 5 points.
    """
    mean, std = train.mean(axis=0), train.std(axis=0)
    z_train = (train - mean) / std
    z_test = (test - mean) / std
    inv = np.linalg.inv(np.cov(z_train.T))
    t2 = np.einsum("ij,jk,ik->i", z_test, inv, z_test)
    n, m = z_train.shape
    grid = np.linspace(0.0, 15.0, 10000)
    below: np.ndarray = np.asarray(stats.f.cdf(grid, m, n - m)) < 0.999
    c_alpha = float(grid[below][-1])
    ucl = m * (n - 1) * (n + 1) / (n * (n - m)) * c_alpha
    smooth = rolling_median(t2, 5)
    return np.asarray(np.nan_to_num(smooth, nan=0.0) > 2.0 * ucl, dtype=int)


# ------------------------------------------------------------------------- SGR
@dataclass(frozen=True)
class Setting:
    """One SGR setting: the requested rate and the rows per action.

    Attributes:
        name: Its name in the table.
        false_alarm: The requested false-alarm rate per action (calibrate's).
        rows: Rows (inputs) per action.
        directions: Eq. 1's directions (``calibrate --directions``).
    """

    name: str
    false_alarm: float
    rows: int
    directions: str = "auto"


#: The settings tried, every one reported.
SETTINGS = tuple(
    Setting(f"rate {rate:g}, {rows} rows", rate, rows)
    for rows in (5, 10)
    for rate in (0.01, 0.05, 0.1)
)


def _base() -> object:
    import sgreward

    return sgreward.paper_config().with_predictor(kind="linear")


def sgr_flags(
    train: np.ndarray, test: np.ndarray, setting: Setting
) -> tuple[np.ndarray, tuple[float, float]]:
    """SGR's flags on the test rows, calibrated on the training rows; the stated rate.

    Returns:
        A 0/1 flag per test row (its action indicated danger), and the rate the
        calibration stated before evaluating (time blocks held out: their mean and their
        worst; NaN if none).
    """
    from sgreward.calibration import fit_calibration

    rows = setting.rows
    blocks = [train[k : k + rows] for k in range(0, train.shape[0] - rows + 1, rows)]
    cal = fit_calibration(
        blocks,
        list(SENSORS),
        setting.false_alarm,
        base=_base(),  # type: ignore[arg-type]
        choose_predictor=False,
        directions=setting.directions,
        fast_tails=True,
    )
    gen = cal.generator
    assert gen is not None
    flags = np.zeros(test.shape[0], dtype=int)
    for k in range(0, test.shape[0], rows):
        flags[k : k + rows] = int(bool(gen.evaluate_action(test[k : k + rows]).active.any()))
    b = cal.blocks
    return flags, (math.nan, math.nan) if b is None else (b.rate, b.worst)


def choose(validation: dict[str, float], settings: Sequence[Setting]) -> str:
    """The rule: from FAR (%) on anomaly-free.csv's rows after 400, the setting to use.

    Among the settings whose FAR there is at most twice their requested rate, the most
    sensitive (the largest rate, then the shortest action); if none, the lowest FAR.
    """
    kept = [s for s in settings if validation[s.name] <= 2.0 * 100.0 * s.false_alarm]
    if kept:
        return max(kept, key=lambda s: (s.false_alarm, -s.rows)).name
    return min(settings, key=lambda s: validation[s.name]).name


def run_detector(
    files: Sequence[SkabFile], detector: Callable[[np.ndarray, np.ndarray], np.ndarray]
) -> tuple[dict[str, float], float]:
    """A baseline's pooled scores over the files, and its seconds."""
    start = time.perf_counter()
    pred = [detector(f.train, f.test) for f in files]
    seconds = time.perf_counter() - start
    return pointwise([f.labels for f in files], pred), seconds


def run_sgr(files: Sequence[SkabFile], setting: Setting) -> dict[str, Any]:
    """A setting's pooled scores, per-file rows, the stated rate and the seconds."""
    start = time.perf_counter()
    pred, stated, worst, per_file = [], [], [], []
    for f in files:
        t0 = time.perf_counter()
        flags, (rate, high) = sgr_flags(f.train, f.test, setting)
        pred.append(flags)
        stated.append(rate)
        worst.append(high)
        normal = f.labels == 0
        per_file.append(
            {
                "file": f.name,
                "far": 100.0 * float(flags[normal].mean()) if normal.any() else None,
                "stated": rate,
                "stated_worst_block": high,
                "seconds": round(time.perf_counter() - t0, 3),
            }
        )
    seconds = time.perf_counter() - start
    finite = [r for r in stated if math.isfinite(r)]
    highs = [r for r in worst if math.isfinite(r)]
    return {
        **pointwise([f.labels for f in files], pred),
        "stated_mean": 100.0 * float(np.mean(finite)) if finite else None,
        "stated_rate": 100.0 * float(np.mean(highs)) if highs else None,
        "seconds": round(seconds, 2),
        "files": per_file,
    }


def _within(far: float, stated: float | None) -> bool | None:
    """Whether a realized rate came within 2x of the stated one (either way)."""
    if stated is None or stated <= 0.0:
        return None
    return bool(0.5 <= far / stated <= 2.0)


def validation_far(free: SkabFile, setting: Setting) -> float:
    """FAR (%) on anomaly-free.csv after its first 400 rows, calibrated on those rows."""
    flags, _ = sgr_flags(free.train, free.test, setting)
    return 100.0 * float(flags.mean())


# ------------------------------------------------------------------------ main
def figure(rows: list[dict[str, Any]], chosen: str, path: Path) -> None:
    """FAR against MAR: the leaderboard's points and every SGR setting's."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(7.5, 5.5), layout="constrained")
    FigureCanvasAgg(fig)
    ax = fig.subplots()
    for name, (far, mar, _) in LEADERBOARD.items():
        ax.plot(far, mar, "s", color="0.45", ms=6)
        ax.annotate(name, (far, mar), fontsize=7, xytext=(4, 3), textcoords="offset points")
    for row in rows:
        far, mar = float(row["far"]), float(row["mar"])
        best = row["setting"] == chosen
        ax.plot(far, mar, "*" if best else "o", color="C3" if best else "C0", ms=12 if best else 6)
        label = str(row["setting"]) + (" (chosen)" if best else "")
        ax.annotate(label, (far, mar), fontsize=7, color="C3" if best else "C0",
                    xytext=(4, -9), textcoords="offset points")  # fmt: skip
    ax.set_xlabel("FAR, % (false alarms among the test part's normal points)")
    ax.set_ylabel("MAR, % (missed anomalous points)")
    ax.set_title("SKAB, leaderboard protocol: SGR settings (blue) and the leaderboard (grey)",
                 fontsize=9)  # fmt: skip
    ax.grid(True, alpha=0.3)
    ax.set_xlim(left=0)
    ax.set_ylim(bottom=0)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, format="png", dpi=110)


def main(argv: Sequence[str] | None = None) -> int:
    """Run the protocol; print the table; write OUT/skab.json and the figure."""
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--data", type=Path, required=True, help="SKAB's data folder or checkout")
    p.add_argument("--out", type=Path, required=True, help="where skab.json goes")
    p.add_argument("--files", type=int, help="only the first N files (a quick check)")
    p.add_argument("--settings", nargs="+", help="only these settings (names as in the table)")
    p.add_argument("--figure", type=Path, default=ROOT / "docs" / "images" / "skab.png")
    p.add_argument("--no-figure", action="store_true")
    args = p.parse_args(argv)
    files, free = skab_files(args.data)
    files = files[: args.files] if args.files else files
    settings = [s for s in SETTINGS if not args.settings or s.name in args.settings]
    if not settings:
        sys.exit(f"--settings: none of {args.settings} is a setting: {[s.name for s in SETTINGS]}")
    print(f"SKAB: {len(files)} files, {sum(f.test.shape[0] for f in files)} test points")
    checks = {}
    for name, detector in (("Isolation forest", isolation_forest), ("T-squared", t_squared)):
        scores, seconds = run_detector(files, detector)
        checks[name] = {**scores, "seconds": round(seconds, 2), "leaderboard": LEADERBOARD[name]}
        board = LEADERBOARD[name]
        print(f"{name:>16}: FAR {scores['far']:6.2f}  MAR {scores['mar']:6.2f}  F1 "
              f"{scores['f1']:.2f}  (leaderboard {board[0]}, {board[1]}; "
              f"{seconds:.1f} s)")  # fmt: skip
    validation = {s.name: validation_far(free, s) for s in settings}
    chosen = choose(validation, settings)
    rows: list[dict[str, Any]] = []
    for s in settings:
        result = run_sgr(files, s)
        row = {
            "setting": s.name,
            "requested_rate": s.false_alarm,
            "far": result["far"],
            "mar": result["mar"],
            "f1": result["f1"],
            "rows_per_action": s.rows,
            "anomaly_free_far": validation[s.name],
            "stated_rate": result["stated_rate"],
            "stated_mean": result["stated_mean"],
            "within_2x": _within(result["far"], result["stated_rate"]),
            "seconds": result["seconds"],
            "files": result["files"],
            "config": asdict(s),
        }
        rows.append(row)
        stated = result["stated_rate"]
        print(f"{s.name:>22}: FAR {row['far']:6.2f}  MAR {row['mar']:6.2f}  F1 {row['f1']:.2f}  "
              f"(stated {'-' if stated is None else f'{stated:.2f}'}, within 2x: "
              f"{row['within_2x']}; anomaly-free FAR {validation[s.name]:.2f}; "
              f"{result['seconds']} s)" + ("  <- chosen" if s.name == chosen else ""))  # fmt: skip
    args.out.mkdir(parents=True, exist_ok=True)
    summary = {
        "data": str(args.data),
        "files": [f.name for f in files],
        "protocol": f"first {TRAIN_ROWS} rows train, the rest test; pointwise, pooled; %",
        "checks": checks,
        "settings": rows,
        "chosen": chosen,
        "rule": choose.__doc__.splitlines()[0] if choose.__doc__ else "",
    }
    (args.out / "skab.json").write_text(json.dumps(summary, indent=1) + "\n")
    with (args.out / "skab_files.csv").open("w", newline="") as fh:
        writer = csv.writer(fh, lineterminator="\n")
        writer.writerow(["setting", "file", "far", "stated_worst_block", "seconds"])
        for row in rows:
            for f in row["files"]:
                writer.writerow([row["setting"], f["file"], f["far"], f["stated_worst_block"],
                                 f["seconds"]])  # fmt: skip
    if not args.no_figure:
        figure(rows, chosen, args.figure)
    print(f"chosen by the rule: {chosen} -> {args.out / 'skab.json'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
