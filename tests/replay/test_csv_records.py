"""Logs and output folders (issue 24, part B): exact lines, bounded skips, regular files.

Every test here failed on the code before issue 24's part B (see each docstring).
"""

from __future__ import annotations

import csv
import io
from pathlib import Path

import pytest

import sgreward
import sgreward.envs
from _support.cli_files import NAMES
from _support.cli_files import log_rows as _rows
from _support.cli_files import write_log as _write
from sgreward import (
    RewardGenerator,
    SensorInputError,
    paper_config,
)
from sgreward.replay import evaluate_log


def _generator() -> RewardGenerator:
    return RewardGenerator.from_config(paper_config())


def _replay(path: Path, skip_bad: bool, per: int = 10):
    replay = evaluate_log(path, _generator(), inputs_per_action=per, skip_bad=skip_bad)
    return replay, list(replay)


# ------------------------------------------------------------------ line numbers
def test_an_unterminated_quote_is_named_at_its_own_line(tmp_path):
    """Old code: the error named line 302 (the end of the file), not line 52."""
    rows = _rows(301)
    # data row 50 is physical line 52 (header line 1, rows from line 2)
    log = _write(tmp_path / "log.csv", rows, {50: '1.00,"open quote,5.0,30.0,0'})
    with pytest.raises(SensorInputError) as info:
        _replay(log, skip_bad=False)
    assert str(info.value).startswith(f"{log}:52: "), str(info.value)


def test_skip_bad_skips_only_the_line_of_an_unterminated_quote(tmp_path):
    """Old code: lines 53-302 were dropped with one row reported skipped."""
    rows = _rows(301)
    log = _write(tmp_path / "log.csv", rows, {50: '1.00,"open quote,5.0,30.0,0'})
    replay, actions = _replay(log, skip_bad=True)
    assert replay.skipped == 1
    assert replay.rows == 301
    assert sum(a.n_inputs for a in actions) == 300
    assert actions[-1].last_line == 302
    # the same numbers as the log without the bad line
    clean = _write(tmp_path / "clean.csv", rows[:50] + rows[51:])
    _, expected = _replay(clean, skip_bad=False)
    assert [a.reward for a in actions] == [a.reward for a in expected]


def test_a_quote_in_an_ignored_last_column_does_not_swallow_the_file(tmp_path):
    """Old code: the rest of the file became one ignored field; the row was accepted."""
    rows = _rows(100)
    for row in rows:  # put the note last, so that its quote runs to the end of the file
        row.append(row.pop(1))
    text = io.StringIO()
    w = csv.writer(text, lineterminator="\n")
    w.writerow(["time", *NAMES, "note"])
    for i, row in enumerate(rows):
        if i == 10:
            text.write(",".join(row[:-1]) + ',"never closed\n')
        else:
            w.writerow(row)
    log = tmp_path / "log.csv"
    log.write_text(text.getvalue())
    replay, actions = _replay(log, skip_bad=True)
    assert replay.skipped == 1
    assert sum(a.n_inputs for a in actions) == 99
    assert "log.csv:12:" in replay.skipped_examples[0]


def test_quoted_newlines_give_the_records_first_line(tmp_path):
    """Old code: a record spanning lines 5-7 was reported at line 7, its last line."""
    rows = _rows(20)
    rows[3][1] = "two\nlines\nof note"  # data row 3 starts at line 5 and spans 5-7
    rows[8][2] = "x"  # a bad cell at data row 8: line 5 + 3 + 4 = 12
    log = _write(tmp_path / "log.csv", rows)
    with pytest.raises(SensorInputError, match=r"log\.csv:12: column 'vibration'"):
        _replay(log, skip_bad=False)
    rows[8][2] = "5.0"
    log = _write(tmp_path / "log.csv", rows)
    replay, actions = _replay(log, skip_bad=False, per=4)
    assert replay.rows == 20
    assert actions[0].last_line == 5  # the multi-line row starts at line 5
    assert actions[1].first_line == 8


def test_a_bad_record_spanning_lines_costs_only_its_first_line(tmp_path):
    """Old code: a stray quote paired with a later one and the lines between were dropped.

    (Had the record the two quotes make been a valid row, it would be one: CSV allows a
    quoted field to hold newlines.)
    """
    rows = _rows(40)
    raw = {5: '0.10,"stray,5.0,30.0,0', 15: 'late",5.0'}
    log = _write(tmp_path / "log.csv", rows, raw)
    replay, actions = _replay(log, skip_bad=True)
    assert replay.skipped == 2  # the two lines, each on its own
    assert sum(a.n_inputs for a in actions) == 38
    assert any(":7:" in m for m in replay.skipped_examples)


def test_a_line_longer_than_the_bound_is_one_bad_record(tmp_path, monkeypatch):
    """Old code: csv's field limit error ended the row at the wrong line (or read it whole)."""
    import sgreward.replay.log as log_module

    monkeypatch.setattr(log_module, "MAX_LINE_CHARS", 1000)
    rows = _rows(30)
    log = _write(tmp_path / "log.csv", rows, {4: "1," * 3000})
    replay, actions = _replay(log, skip_bad=True)
    assert replay.skipped == 1
    assert sum(a.n_inputs for a in actions) == 29
    assert "log.csv:6:" in replay.skipped_examples[0]
    assert "longer than 1000" in replay.skipped_examples[0]


CONFIG = sgreward.paper_config()


def test_csv_numbers_are_plain_ascii(tmp_path):
    log = tmp_path / "log.csv"
    log.write_text("vibration,temperature,collision\n1_0,20,0\n١٢,20,0\n2,20,0\n", "utf-8")
    replay = evaluate_log(log, RewardGenerator.from_config(CONFIG), 10, skip_bad=True)
    records = list(replay)
    assert replay.skipped == 2
    assert records[0].n_inputs == 1
