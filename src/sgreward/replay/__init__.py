"""Replay of recorded sensor logs through SGR (``sgreward evaluate``).

* :mod:`sgreward.replay.log`: streaming a CSV log, action by action
  (:func:`evaluate_log`; its lines and cells: :mod:`sgreward.replay._csv_text`);
* :mod:`sgreward.replay.actions`: rows grouped into actions, evaluated and recorded;
* :mod:`sgreward.replay.bag`: a ROS 2 bag (:mod:`~sgreward.replay._bag_file`,
  :mod:`~sgreward.replay._bag_schema`, :mod:`~sgreward.replay._bag_stream`);
* :mod:`sgreward.replay.report`: writing the results (``actions.csv``, a plot, a summary).
"""

from sgreward.replay.actions import ActionRecord
from sgreward.replay.log import LogReplay, evaluate_log

__all__ = ["ActionRecord", "LogReplay", "evaluate_log"]
