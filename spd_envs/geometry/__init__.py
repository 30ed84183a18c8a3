"""Geometry of the manifold of symmetric positive definite (SPD) matrices.

The public import path is :mod:`spd_envs.manifold` (``from spd_envs import
manifold``); this package holds the code, one module a topic:

- :mod:`~spd_envs.geometry.validation`: ``check_spd``, ``check_symmetric``,
  ``is_spd``, ``project_spd``;
- :mod:`~spd_envs.geometry.functions`: ``sqrtm``, ``invsqrtm``, ``logm``,
  ``expm``, ``powm``;
- :mod:`~spd_envs.geometry.riemannian`: ``log_map``, ``exp_map``, ``transport``,
  ``geodesic``, ``whitened_log``, ``whitened_exp``;
- :mod:`~spd_envs.geometry.mandel`: ``vec``, ``mat``, ``congruence_matrix``;
- :mod:`~spd_envs.geometry.distances`: ``log_euclidean``, ``jbld``,
  ``affine_invariant``, ``distance``;
- :mod:`~spd_envs.geometry.means`: ``frechet_mean``;
- :mod:`~spd_envs.geometry.sampling`: ``random_spd``;
- :mod:`~spd_envs.geometry.kernels` and :mod:`~spd_envs.geometry.spd2`: the
  internal fast path (unchecked kernels, and the closed forms for 2x2), whose
  preconditions their docstrings state.

Plain functions over batches: every function takes arrays of shape
``(..., m, m)`` (tangent vectors are symmetric ``(..., m, m)`` arrays, Mandel
vectors are ``(..., n)`` arrays with ``n = m (m + 1) / 2``) and broadcasts over
the leading axes.

Log/Exp maps and parallel transport use the affine-invariant metric
(Pennec et al. 2006), base point first as in the maths:
``log_map(base, point)`` is :math:`\\mathrm{Log}_{base}(point)`.

Matrix functions of symmetric matrices are computed from one symmetric
eigendecomposition (the closed forms of :mod:`spd_envs.geometry.spd2` for
``m = 2``, :func:`numpy.linalg.eigh` otherwise) and the results are symmetrized.

Numerical range: every function accepts any finite input its validator
accepts and returns finite values or raises a ``ValueError`` that says the
result overflows (never NaN or inf). Inputs are rescaled by powers of two
first (exact), so ``logm``, ``sqrtm``, ``log_map``, ``transport`` and the
distances work across the whole float64 range; a whitened matrix
:math:`A^{-1/2} B A^{-1/2}` of an SPD pair is never refused as indefinite,
however ill-conditioned the pair (see "Numerical range" in
docs/conventions.md). Complex input is refused, not cut to its real part.
"""

from spd_envs.geometry.distances import Metric, affine_invariant, distance, jbld, log_euclidean
from spd_envs.geometry.functions import expm, invsqrtm, logm, powm, sqrtm
from spd_envs.geometry.mandel import congruence_matrix, mat, vec
from spd_envs.geometry.means import (
    ConvergenceError,
    ConvergenceWarning,
    FrechetMeanInfo,
    frechet_mean,
)
from spd_envs.geometry.riemannian import (
    exp_map,
    geodesic,
    log_map,
    transport,
    whitened_exp,
    whitened_log,
)
from spd_envs.geometry.sampling import MAX_RANDOM_COND, random_spd
from spd_envs.geometry.validation import (
    SYMMETRY_RTOL,
    check_spd,
    check_symmetric,
    is_spd,
    project_spd,
)

__all__ = [
    "ConvergenceWarning",
    "ConvergenceError",
    "FrechetMeanInfo",
    "sqrtm",
    "invsqrtm",
    "logm",
    "expm",
    "powm",
    "log_map",
    "exp_map",
    "transport",
    "geodesic",
    "whitened_log",
    "whitened_exp",
    "vec",
    "mat",
    "congruence_matrix",
    "log_euclidean",
    "jbld",
    "affine_invariant",
    "distance",
    "frechet_mean",
    "is_spd",
    "check_spd",
    "check_symmetric",
    "project_spd",
    "random_spd",
    "Metric",
    "SYMMETRY_RTOL",
    "MAX_RANDOM_COND",
]
