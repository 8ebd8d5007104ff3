"""Cubature rules and the square-root cubature Kalman filter for weight estimation.

* :func:`cubature_rule` -- unit points and weights of the "ckf3", "jia5" and "stroud53" rules;
* :class:`SquareRootCKF` -- a batch of square-root CKFs for random-walk weight vectors
  (QR triangularisation, Cholesky downdates for negative weights, the guard of
  ``docs/algorithms.md`` 2.4), with the pure functions it is built from;
* :class:`CovarianceCKF` -- the covariance-form reference.
"""

from .cubature import RULES, cubature_rule, n_points, rule_degree
from .srckf import (
    DEFAULT_GUARD_EPS,
    CovarianceCKF,
    MeasurementUpdate,
    SquareRootCKF,
    chol_downdate,
    chol_update,
    ckf_measurement_update,
    cubature_points,
    guard_pzz,
    guard_scalar,
    rank1_apply,
    rank1_factor,
    resolve_guard_eps,
    sr_measurement_update,
    sr_time_update,
    sr_update_scalar_structured,
    tria,
)

__all__ = [
    "RULES",
    "cubature_rule",
    "n_points",
    "rule_degree",
    "DEFAULT_GUARD_EPS",
    "CovarianceCKF",
    "MeasurementUpdate",
    "SquareRootCKF",
    "chol_downdate",
    "chol_update",
    "ckf_measurement_update",
    "cubature_points",
    "guard_pzz",
    "guard_scalar",
    "resolve_guard_eps",
    "sr_measurement_update",
    "rank1_apply",
    "rank1_factor",
    "sr_time_update",
    "sr_update_scalar_structured",
    "tria",
]
