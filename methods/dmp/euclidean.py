"""The entry-wise (Euclidean) DMP: one classical DMP per independent matrix entry.

The baseline the geometry-aware DMP argues against: the coordinates are the
upper-triangle entries :math:`y = (X_{ij})_{i \\le j}`, each driven by its
own DMP with :class:`methods.SPDDMP`'s gains, basis and goal filter
(:mod:`methods.dmp.coordinate`), and the output is the symmetric matrix with
those entries. Nothing keeps it positive definite: a convex combination of
SPD matrices is SPD, but the forcing term and the attractor's overshoot are
not convex combinations, so a profile towards a goal far from the
demonstrated one can leave the cone mid-movement. :meth:`EuclideanDMP.reproduce`
returns such matrices as computed (showing that is the point of the
baseline); :meth:`EuclideanDMP.act`, which feeds an environment, refuses them
with the environment's own action check, or projects them when
``project=True``.
"""

from __future__ import annotations

from typing import ClassVar

import numpy as np
from numpy.typing import ArrayLike, NDArray

from methods.dmp.coordinate import SPD_DMP_DEFAULTS, CoordinateDMP
from methods.registry import register
from spd_envs._validation import boolean, positive_float
from spd_envs.manifold import project_spd
from spd_envs.spaces import SPDSpace

__all__ = ["EuclideanDMP"]


class EuclideanDMP(CoordinateDMP):
    """DMP on the upper-triangle entries of the matrix (the Euclidean baseline).

    .. math:: y = \\phi(X) = (X_{ij})_{i \\le j}, \\qquad
              \\phi^{-1}(y)_{ij} = \\phi^{-1}(y)_{ji} = y_{ij}

    Parameters
    ----------
    n_basis, alpha_z, beta_z, alpha_x, alpha_g, regularization
        As in :class:`methods.SPDDMP` (same defaults).
    project : bool
        What :meth:`act` does with a matrix that is not positive definite:
        False (default) raises the environment's action error; True projects
        it onto the SPD cone (:func:`spd_envs.manifold.project_spd`,
        eigenvalues floored at ``min_eig``) and counts it in ``n_projected_``.
        :meth:`reproduce` never projects.
    min_eig : float
        Floor of the projected eigenvalues, > 0. Pass the environment's
        ``min_stiffness`` (10 N/m by default) for an action it accepts.

    Attributes
    ----------
    n_projected_ : int
        Matrices :meth:`act` projected since the last :meth:`reset`.
    """

    method: ClassVar[str] = "euclidean-dmp"
    spd_output: ClassVar[bool] = False

    def __init__(
        self,
        n_basis: int = SPD_DMP_DEFAULTS["n_basis"],
        *,
        alpha_z: float = SPD_DMP_DEFAULTS["alpha_z"],
        beta_z: float | None = SPD_DMP_DEFAULTS["beta_z"],
        alpha_x: float = SPD_DMP_DEFAULTS["alpha_x"],
        alpha_g: float = SPD_DMP_DEFAULTS["alpha_g"],
        regularization: float = SPD_DMP_DEFAULTS["regularization"],
        project: bool = False,
        min_eig: float = 1e-8,
    ) -> None:
        super().__init__(
            n_basis,
            alpha_z=alpha_z,
            beta_z=beta_z,
            alpha_x=alpha_x,
            alpha_g=alpha_g,
            regularization=regularization,
        )
        self.project = project
        self.min_eig = min_eig

    def _gains(self) -> tuple[int, float, float, float, float, float]:
        boolean(self.project, "project")
        positive_float(self.min_eig, "min_eig")
        return super()._gains()

    @staticmethod
    def _encode(x: NDArray[np.float64]) -> NDArray[np.float64]:
        rows, cols = np.triu_indices(x.shape[-1])
        return x[..., rows, cols]

    @staticmethod
    def _decode(y: NDArray[np.float64], m: int) -> NDArray[np.float64]:
        rows, cols = np.triu_indices(m)
        out = np.empty(y.shape[:-1] + (m, m))
        out[..., rows, cols] = y
        out[..., cols, rows] = y
        return out

    def reset(
        self,
        *,
        dt: float,
        goal: ArrayLike | None = None,
        start: ArrayLike | None = None,
        tau: float | None = None,
    ) -> None:
        """Start an online rollout (see :meth:`CoordinateDMP.reset`); ``n_projected_ = 0``."""
        super().reset(dt=dt, goal=goal, start=start, tau=tau)
        # The environment's own check with bounds that only demand positive definiteness.
        self._positive = SPDSpace(self._m, float(np.finfo(float).tiny), float(np.finfo(float).max))
        self.n_projected_ = 0

    def act(self, observation: ArrayLike | None = None) -> NDArray[np.float64]:
        """The matrix of the current control period, checked; step on.

        Returns
        -------
        ndarray, shape (m, m)
            Positive definite: as computed, or projected when ``project=True``.

        Raises
        ------
        ValueError
            When the matrix is not positive definite and ``project`` is False:
            the environment's action error, raised before it reaches it.
        """
        state = self._state("act")
        k = state["k"]
        out = self._step_online()
        try:
            self._positive.eig_lists(out, "action")
        except ValueError as exc:
            if not self.project:
                raise ValueError(
                    f"EuclideanDMP left the SPD cone at step {k} (t = {k * state['dt']:.4g} s "
                    f"after the start): {exc}; or pass project=True to project such actions "
                    "and count them in n_projected_"
                ) from None
            self.n_projected_ += 1
            return project_spd(out, self.min_eig)
        return out


register("euclidean-dmp", EuclideanDMP, label="Euclidean DMP")
