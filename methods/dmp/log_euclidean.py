"""The Log-Euclidean DMP: a classical DMP on the Mandel vector of the matrix logarithm.

The coordinates are :math:`y = vec(\\mathrm{logm} X)` (Mandel: the diagonal
first, then :math:`\\sqrt 2` times the superdiagonals, see
docs/conventions.md); each runs its own DMP with :class:`methods.SPDDMP`'s
gains, basis and goal filter (:mod:`methods.dmp.coordinate`), and the output
is :math:`\\mathrm{expm}(mat(y))`, SPD by construction. This is the DMP of the
Log-Euclidean metric (Arsigny et al. 2006), whose geodesics are straight
lines in :math:`\\mathrm{logm}`: cheap (one eigendecomposition per sample on
the way out) and the strongest simple rival of the affine-invariant SPD-DMP.
"""

from __future__ import annotations

from typing import ClassVar

import numpy as np
from numpy.typing import NDArray

from methods.dmp.coordinate import CoordinateDMP
from methods.registry import register
from spd_envs.geometry.kernels import apply, mat, vec

__all__ = ["LogEuclideanDMP"]


class LogEuclideanDMP(CoordinateDMP):
    """DMP on :math:`vec(\\mathrm{logm} X)` (Mandel), output :math:`\\mathrm{expm}`.

    .. math:: y = \\phi(X) = vec(\\mathrm{logm}\\, X), \\qquad
              \\phi^{-1}(y) = \\mathrm{expm}(mat(y))

    Parameters
    ----------
    n_basis, alpha_z, beta_z, alpha_x, alpha_g, regularization
        As in :class:`methods.SPDDMP` (same defaults).
    """

    method: ClassVar[str] = "log-euclidean-dmp"

    @staticmethod
    def _encode(x: NDArray[np.float64]) -> NDArray[np.float64]:
        return vec(apply(x, np.log, name="X"))

    @staticmethod
    def _decode(y: NDArray[np.float64], m: int) -> NDArray[np.float64]:
        return apply(mat(y, m), np.exp, positive=False)


register("log-euclidean-dmp", LogEuclideanDMP, label="Log-Euclidean DMP")
