"""Sensor constants set from a recording of normal operation (``sgreward calibrate``).

* :mod:`sgreward.calibration.fit`: :func:`calibrate` and :func:`fit_calibration`;
* :mod:`sgreward.calibration._maxima`: the per-action statistics of normal operation;
* :mod:`sgreward.calibration._thresholds`: the thresholds and constants set from them;
* :mod:`sgreward.calibration._tail`: tail quantiles of per-action maxima;
* :mod:`sgreward.calibration.report`: the config file, a plot and a report.
"""

from sgreward.calibration.fit import (
    INDICATORS,
    Calibration,
    SensorCalibration,
    calibrate,
    fit_calibration,
)

__all__ = ["INDICATORS", "Calibration", "SensorCalibration", "calibrate", "fit_calibration"]
