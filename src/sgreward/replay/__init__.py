"""Replay of recorded sensor logs through SGR (``sgreward evaluate``).

* :mod:`sgreward.replay.log`: streaming a CSV log, action by action
  (:func:`evaluate_log`);
* :mod:`sgreward.replay.report`: writing the results (``actions.csv``, a plot, a summary).
"""

from sgreward.replay.log import ActionRecord, LogReplay, evaluate_log

__all__ = ["ActionRecord", "LogReplay", "evaluate_log"]
