"""Square-root cubature Kalman filter for a random-walk parameter (weight) vector.

The filter estimates :math:`w \\in R^n` with the model

.. math::

    w_k = w_{k-1} + \\eta_k,\\ \\eta_k \\sim N(0, Q), \\qquad
    z_k = h(w_k) + v_k,\\ v_k \\sim N(0, R),

for a **batch** of independent filters at once (leading axis ``B``, e.g. the 4 joints of the
arm), vectorised over the filters and over the cubature points with numpy. The state is the
mean ``x`` (B, n) and a lower-triangular square root ``S`` (B, n, n) of the covariance,
:math:`P = S S^T`.

Time update (``docs/algorithms.md`` 2.1)
    For :math:`f(w) = w` the cubature step is exact: :math:`\\hat w_{k|k-1} = \\hat w_{k-1}` and
    :math:`S_{k|k-1} = \\mathrm{tria}([S_{k-1},\\ S_Q])` (QR triangularisation), or
    :math:`S_{k|k-1} = S_{k-1}` when ``Q`` is None or 0 (the paper).
Measurement update (2.2, 2.3)
    Points :math:`X_i = \\hat x + S\\xi_i`, :math:`Z_i = h(X_i)`, :math:`\\hat z = \\sum W_i Z_i`,
    :math:`P_{zz} = \\sum W_i (Z_i - \\hat z)(Z_i - \\hat z)^T + R`,
    :math:`P_{xz} = \\sum W_i (X_i - \\hat x)(Z_i - \\hat z)^T`, :math:`K = P_{xz} P_{zz}^{-1}`,
    :math:`\\hat x^+ = \\hat x + K\\nu` with the innovation :math:`\\nu = z - \\hat z` (or any
    signed surrogate supplied by the caller), and :math:`P^+ = P - K P_{zz} K^T`, computed in
    square-root form by one of two exact methods:

    * ``"tria"`` (Arasaratnam & Haykin, Joseph-like):
      :math:`S^+ = \\mathrm{tria}([\\sqrt{W_i}\\,d_i\\ (W_i > 0),\\ K S_R])` with
      :math:`d_i = (X_i - \\hat x) - K(Z_i - \\hat z)`, followed by one Cholesky downdate with
      :math:`\\sqrt{|W_i|}\\,d_i` for every negative weight (the split form of 2.3);
    * ``"rank1"`` (scalar measurements only): :math:`S^+ = \\mathrm{chol}_-(S, K\\sqrt{P_{zz}})`,
      a single rank-one downdate.

    Both are exact; numerically the split form subtracts the negative-weight terms from a
    large positive sum, and when the measurement has strong odd terms (e.g. a cubic) and a
    tiny ``R`` that cancellation can make a downdate fail (counted, prior kept), whereas the
    single rank-one downdate is protected by the guard (:math:`\\lVert S^{-1}v\\rVert^2 \\le
    1 - \\varepsilon`). The controllers therefore use ``"rank1"``.

Guard for signed weights (2.4)
    The posterior is positive definite iff :math:`C = P_{zz} - P_{xz}^T P^{-1} P_{xz} \\succ 0`.
    With negative cubature weights this can fail. For a scalar measurement the guard fires
    when :math:`C \\le \\varepsilon P_{zz}` and then sets
    :math:`P_{zz} \\leftarrow P_{xz}^T P^{-1} P_{xz} / (1 - \\varepsilon)` (a local inflation of
    ``R``). For ``p > 1`` measurements it fires unless :math:`P_{zz} \\succ 0` and every
    eigenvalue :math:`\\mu` of :math:`L^{-1} B L^{-T}` (:math:`P_{zz} = L L^T`,
    :math:`B = P_{xz}^T P^{-1} P_{xz}`) is below :math:`1 - \\varepsilon`; it then scales the
    offending eigen-directions to :math:`\\mu/(1-\\varepsilon)`. If :math:`P_{zz}` itself is not
    positive definite, a scalar :math:`P_{zz}` becomes :math:`B/(1-\\varepsilon) + R` (the added
    ``R`` keeps it positive when :math:`P_{xz} = 0`), while for ``p > 1`` the update is skipped.
    Whenever an update cannot be completed (an indefinite :math:`P_{zz}` with ``p > 1``, or a
    downdate that fails numerically), that filter keeps its prior mean and square root and the
    failure is counted: the filter never produces a NaN.

The code lives in four modules, re-exported here: :mod:`.algebra` (square-root building
blocks), :mod:`.guard`, :mod:`.updates` (the measurement updates and :class:`SquareRootCKF`)
and :mod:`.reference` (:class:`CovarianceCKF`, the plain covariance-form CKF with the same
rules and the same guard, used as the test reference).
"""

from __future__ import annotations

from .algebra import (
    chol_downdate,
    chol_update,
    cubature_points,
    rank1_apply,
    rank1_factor,
    sr_time_update,
    tria,
)
from .guard import DEFAULT_GUARD_EPS, guard_pzz, guard_scalar, resolve_guard_eps
from .reference import CovarianceCKF, ckf_measurement_update
from .updates import (
    MeasurementUpdate,
    SquareRootCKF,
    sr_measurement_update,
    sr_update_scalar_structured,
)

__all__ = [
    "tria",
    "chol_update",
    "chol_downdate",
    "cubature_points",
    "sr_time_update",
    "sr_measurement_update",
    "sr_update_scalar_structured",
    "rank1_factor",
    "rank1_apply",
    "ckf_measurement_update",
    "guard_pzz",
    "guard_scalar",
    "resolve_guard_eps",
    "DEFAULT_GUARD_EPS",
    "MeasurementUpdate",
    "SquareRootCKF",
    "CovarianceCKF",
]
