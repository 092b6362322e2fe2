"""The paper's equations: indicators -> sensor evaluation -> integration -> reward.

* :mod:`sgreward.core.indicators`: Eqs. 1, 4, 7 and their combination, Eqs. 9-11;
* :mod:`sgreward.core.sensor`: a sensor's constants and its per-input pass, Eqs. 2, 3, 8, 12;
* :mod:`sgreward.core.predictors` (with :mod:`~sgreward.core._svr_solver`): the input predictor,
  Eqs. 5-6;
* :mod:`sgreward.core.integration`: Eqs. 13-17;
* :mod:`sgreward.core.generator`: the reward generator, Eqs. 30-31 with ``r_EX`` given.
"""
