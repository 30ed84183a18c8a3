"""Each demonstration carried onto the query's start by a similarity about the goal, blended.

In whitened Mandel coordinates at the goal :math:`G`,
:math:`y = vec(\\mathrm{logm}(G^{-1/2} X G^{-1/2}))`, every demonstration
ends at :math:`y = 0`. For a new start :math:`y_0` each demonstration
:math:`y_d(u)` (phase :math:`u = (t - t_0) / T_d`) is mapped onto it by the
rotation-and-scale about the goal that takes its own start to :math:`y_0`,

.. math::

    A_d = \\frac{\\|y_0\\|}{\\|y_d(0)\\|} R(y_d(0) \\to y_0),

:math:`R(a \\to b)` the rotation by the angle between :math:`a` and :math:`b`
in their plane, the identity on its orthogonal complement. (A demonstration
that goes out more than ``MAX_EXCURSION`` times as far as it started is
scaled by :math:`\\|y_0\\| / \\rho_d` instead, :math:`\\rho_d` the bounded start
distance of :func:`methods.start_conditioned.start_radii`, so its excursion
is not multiplied without bound.) The carried
demonstrations start at :math:`y_0` and end at the goal; they are blended
with Gaussian weights in that angle,

.. math::

    \\hat y(u) = \\sum_d w_d A_d y_d(u), \\qquad
    w_d \\propto \\exp\\!\\big(-\\theta_d^2 / (2 \\sigma^2)\\big), \\quad
    \\theta_d = \\angle(y_d(0), y_0),

so the demonstrations that started in a similar direction dominate. The
output is :math:`X = G^{1/2} \\mathrm{expm}(mat(\\hat y)) G^{1/2}`, SPD by
construction.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import ClassVar

import numpy as np
from numpy.typing import NDArray

from methods.blends.start_conditioned import (
    StartConditionedMean,
    check_curves,
    check_n_phase,
    phase_curves,
    refuse_starts_at_goal,
    start_radii,
)
from methods.registry import register
from spd_envs import Demonstration
from spd_envs._validation import positive_float

__all__ = ["SimilarityBlend", "similarity"]


def similarity(a: NDArray[np.float64], b: NDArray[np.float64]) -> NDArray[np.float64]:
    """The rotation-and-scale :math:`A` with :math:`A a = b`, shape (n, n).

    .. math::

        A = \\frac{\\|b\\|}{\\|a\\|}\\Big(I + \\sin\\theta\\,(v \\hat a^T - \\hat a v^T)
            + (\\cos\\theta - 1)(\\hat a \\hat a^T + v v^T)\\Big),

    :math:`\\hat a = a / \\|a\\|`, :math:`v` the unit vector of the plane of
    ``a`` and ``b`` orthogonal to :math:`\\hat a`. For opposite vectors the
    plane is completed by the coordinate axis least aligned with ``a``; for
    ``b = 0`` it is the zero matrix.
    """
    na, nb = float(np.linalg.norm(a)), float(np.linalg.norm(b))
    n = a.shape[0]
    if na == 0.0:
        raise ValueError("similarity: the source vector a must be nonzero")
    if nb == 0.0:
        return np.zeros((n, n))
    ua = a / na
    cos = float(np.clip(ua @ (b / nb), -1.0, 1.0))
    v = b / nb - cos * ua
    sin = float(np.linalg.norm(v))
    if sin < 1e-12:
        if cos > 0:
            return np.eye(n) * (nb / na)
        axis = np.eye(n)[np.argmin(np.abs(ua))]
        v = axis - (axis @ ua) * ua
        sin = 0.0
        v = v / np.linalg.norm(v)
    else:
        v = v / sin
    rot = (np.eye(n) + sin * (np.outer(v, ua) - np.outer(ua, v))
           + (cos - 1.0) * (np.outer(ua, ua) + np.outer(v, v)))
    return rot * (nb / na)


class SimilarityBlend(StartConditionedMean):
    """The demonstrations, each rotated and scaled about the goal onto the start, blended.

    Reproduction from a start :math:`X_0` on the times ``t`` (module
    docstring for :math:`\\hat y`), with :math:`u = \\min((t - t_0) / T, 1)`
    and :math:`T` the mean duration:

    .. math:: y(u) = \\hat y(u) + w(u)\\, r - u\\, e, \\qquad w(u) = (1 - u) e^{-5u},

    :math:`r = y_0 - \\hat y(0)` (zero unless :math:`y_0 = 0` or a demonstration's
    scale is bounded, see :meth:`maps`) and
    :math:`e = \\hat y(1)` (the demonstrations' residual at their end), so the
    rollout starts exactly at :math:`X_0` and ends exactly at the goal. A start
    at the goal stays there. Time-driven, like :class:`StartConditionedMean`,
    whose goal handling (congruence to a new goal, no mid-movement switch),
    online rollout and save/load it shares.

    Parameters
    ----------
    bandwidth : float, default 0.3
        :math:`\\sigma` in radians. Large values weight every demonstration
        equally; small ones follow the demonstration whose start direction is
        nearest.
    n_phase : int, optional
        Phase samples of the stored curves; the first demonstration's number
        of samples by default.

    Attributes
    ----------
    curves_ : ndarray, shape (D, P, n)
        The demonstrations on the phase grid ``phase_``.
    phase_, goal_, start_, duration_, t_
        As in :class:`StartConditionedMean`.
    """

    method: ClassVar[str] = "similarity-blend"
    _fitted_attributes: ClassVar[tuple[str, ...]] = (
        "curves_", "phase_", "goal_", "start_", "duration_", "t_",
    )

    def __init__(self, bandwidth: float = 0.3, *, n_phase: int | None = None) -> None:
        self.bandwidth = bandwidth
        self.n_phase = n_phase

    def _check_params(self) -> None:
        positive_float(self.bandwidth, "bandwidth")
        check_n_phase(self.n_phase)

    def fit(self, demos: Demonstration | Sequence[Demonstration]) -> SimilarityBlend:
        """Store the demonstrations in whitened coordinates at their mean goal.

        Raises
        ------
        ValueError
            On bad hyper-parameters, mixed matrix sizes, or a demonstration
            that starts at the goal (it has no direction to rotate).
        """
        self._check_params()
        data = phase_curves(demos, self.n_phase)
        refuse_starts_at_goal(data.curves, "rotate onto a new start")
        self.curves_ = data.curves
        self._store(data)
        return self

    def _check_model_arrays(self, p: int, n: int) -> None:
        refuse_starts_at_goal(check_curves(self.curves_, p, n), "rotate onto a new start")

    def weights(self, y0: NDArray[np.float64]) -> NDArray[np.float64]:
        """The blend weights :math:`w_d` of a whitened start ``y0`` (sum 1), shape (D,)."""
        starts = self.curves_[:, 0]
        norm0 = float(np.linalg.norm(y0))
        if norm0 == 0.0:
            return np.full(len(starts), 1.0 / len(starts))
        cos = starts @ y0 / (np.linalg.norm(starts, axis=1) * norm0)
        logw = -0.5 * (np.arccos(np.clip(cos, -1.0, 1.0)) / self.bandwidth) ** 2
        w = np.exp(logw - logw.max())
        return w / w.sum()

    def maps(self, y0: NDArray[np.float64]) -> list[NDArray[np.float64]]:
        """The maps :math:`A_d` onto the whitened start ``y0``, each (n, n).

        :math:`A_d = \\frac{\\|y_0\\|}{\\rho_d} R(y_d(0) \\to y_0)` with the bounded
        start distance :math:`\\rho_d` of :func:`methods.start_conditioned.start_radii`
        (:math:`\\|y_d(0)\\|` unless the demonstration goes out more than
        ``MAX_EXCURSION`` times as far as it started).
        """
        radii = start_radii(self.curves_)
        return [similarity(c[0], y0) * (np.linalg.norm(c[0]) / rho)
                for c, rho in zip(self.curves_, radii)]

    def _curve(self, y0: NDArray[np.float64], u: NDArray[np.float64]) -> NDArray[np.float64]:
        w = self.weights(y0)
        maps = self.maps(y0)
        blend = sum(wd * self._at(u, c) @ A.T for wd, c, A in zip(w, self.curves_, maps))
        start = sum(wd * A @ c[0] for wd, c, A in zip(w, self.curves_, maps))
        end = sum(wd * A @ c[-1] for wd, c, A in zip(w, self.curves_, maps))
        fade = (1.0 - u) * np.exp(-5.0 * u)
        return blend + fade[:, None] * (y0 - start) - u[:, None] * end


register("similarity-blend", SimilarityBlend, label="Similarity blend")
