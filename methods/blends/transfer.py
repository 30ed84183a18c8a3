"""Demonstrations transferred onto the query's start, blended by how well they transfer.

In whitened Mandel coordinates at the goal :math:`G`,
:math:`y = vec(\\mathrm{logm}(G^{-1/2} X G^{-1/2}))`, every demonstration
:math:`y_d(u)` (phase :math:`u = (t - t_0) / T_d`) ends at :math:`y = 0`. A
*transfer map* carries it onto a new start :math:`y_0`, keeping its end:

``"min-norm"``
    the linear map about the goal closest to the identity (in the Frobenius
    norm) that takes the demonstration's start :math:`a = y_d(0)` to
    :math:`y_0`, :math:`A = I + (y_0 - a) a^T / \\|a\\|^2`: every sample moves
    by the start's offset times its own projection on the start direction,
    so the offset fades as the path nears the goal along that direction;
``"shift"``
    the offset fading linearly with the phase,
    :math:`y_d(u) + (1 - u)(y_0 - a)`;
``"similarity"``
    the rotation and scale about the goal of :class:`methods.SimilarityBlend`.

Each (map, demonstration) pair is a candidate :math:`c_{fd}(u)`. Its weight
combines how near the demonstration started to the query with how well it
transferred onto the *other* demonstrations' starts (a leave-one-out test on
the training data, with the time-tolerant error of
:func:`methods.blends.alignment.time_tolerant_error`):

.. math::

    \\log w_{fd} = -\\frac{\\|y_d(0) - y_0\\|^2}{2 (\\sigma \\bar\\rho)^2}
                   - \\frac{r_{fd} - \\min r}{\\tau\\, \\bar r},
    \\qquad
    r_{fd} = \\frac{\\sum_{e \\ne d} k_e E_{fde}}{\\sum_{e \\ne d} k_e},

:math:`E_{fde}` the error of demonstration :math:`d` carried by map :math:`f`
onto :math:`y_e(0)` against demonstration :math:`e`, :math:`k_e` the first
factor for :math:`e` (the transfers onto starts near the query count most),
:math:`\\bar\\rho` the mean distance of the demonstrations' starts from the
goal and :math:`\\bar r` the mean of :math:`r`. The candidates are re-timed
to the pace of the heaviest one (:func:`methods.blends.alignment.retime_many`) so that
blending does not cut corners, and averaged,
:math:`\\hat y(u) = \\sum w_{fd}\\, \\tilde c_{fd}(u)`. The output is
:math:`X = G^{1/2} \\mathrm{expm}(mat(\\hat y)) G^{1/2}`, SPD by construction.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any, ClassVar

import numpy as np
from numpy.typing import NDArray

from methods.blends.alignment import as_trajectory, retime_many, time_tolerant_error
from methods.blends.similarity import similarity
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
from spd_envs._validation import (
    boolean,
    distinct_choices,
    positive_float,
    positive_int,
    real_array,
)

__all__ = ["MAPS", "NEAR_GOAL", "TransferBlend", "transfer"]

#: The transfer maps, in the order of ``transfer_errors_``.
MAPS: tuple[str, ...] = ("min-norm", "shift", "similarity")

#: Largest ``n_align``: the warping's cost matrix of ``n_align**2`` floats is then 2 GiB.
MAX_ALIGN = 2**14
#: Candidates lighter than this fraction of the heaviest are left out of the blend.
_NEGLIGIBLE = 1e-6
#: Starts nearer the goal than this fraction of the demonstrations' mean start
#: distance get a blend scaled down in proportion (class docstring).
NEAR_GOAL = 0.1


def transfer(
    curve: NDArray[np.float64],
    y0: NDArray[np.float64],
    phase: NDArray[np.float64],
    kind: str,
    *,
    radius: float | None = None,
) -> NDArray[np.float64]:
    """``curve`` (shape (P, n), ending at the goal 0) carried onto the start ``y0``.

    Parameters
    ----------
    curve : ndarray, shape (P, n)
        Whitened coordinates on ``phase``; ``curve[0]`` must be nonzero for
        ``"min-norm"`` and ``"similarity"``.
    y0 : ndarray, shape (n,)
    phase : ndarray, shape (P,)
        From 0 to 1.
    kind : {"min-norm", "shift", "similarity"}
        The map (module docstring).
    radius : float, optional
        The start distance :math:`\\rho \\ge \\|a\\|` that ``"min-norm"`` and
        ``"similarity"`` scale by, :math:`\\|a\\|` by default: min-norm
        becomes :math:`A = I + (y_0 - a) a^T / (\\|a\\| \\rho)` and the
        similarity's scale :math:`\\|y_0\\| / \\rho`, which bounds the gain on a
        curve that goes far beyond its start
        (:func:`methods.start_conditioned.start_radii`).

    Returns
    -------
    ndarray, shape (P, n)
        Starts at ``y0`` (between ``curve[0]`` and the map's image of it for
        ``radius > ||a||``); ends where ``curve`` ends, moved by the map.

    Raises
    ------
    ValueError
        On an unknown ``kind``, mismatched shapes, non-finite input, or a
        curve starting at the goal for a map that needs its start direction.
    """
    if kind not in MAPS:
        raise ValueError(f"kind must be one of {list(MAPS)}; found {kind!r}")
    curve = as_trajectory(curve, "curve")
    y0 = real_array(y0, "y0")
    phase = real_array(phase, "phase")
    if y0.shape != curve.shape[1:] or phase.shape != curve.shape[:1]:
        raise ValueError(
            f"y0 and phase must have shapes {curve.shape[1:]} and {curve.shape[:1]} to match "
            f"curve {curve.shape}; found {y0.shape} and {phase.shape}"
        )
    a = curve[0]
    if kind != "shift" and not np.any(a):
        raise ValueError(
            f"curve starts at the goal, so the {kind!r} map has no start direction to "
            "carry; use kind='shift'"
        )
    norm = float(np.linalg.norm(a))
    rho = norm if radius is None else positive_float(radius, "radius")
    if kind != "shift" and rho < norm:
        raise ValueError(f"radius must be >= ||curve[0]|| = {norm:.6g}; found {rho!r}")
    if kind == "min-norm":
        return curve + np.outer(curve @ a / (norm * rho), y0 - a)
    if kind == "shift":
        return curve + np.outer(1.0 - phase, y0 - a)
    return curve @ (similarity(a, y0) * (norm / rho)).T


class TransferBlend(StartConditionedMean):
    """Demonstrations carried onto the start, weighted by proximity and transfer error.

    Reproduction from a start :math:`X_0` on the times ``t`` (module
    docstring for :math:`\\hat y`), with :math:`u = \\min((t - t_0) / T, 1)`
    and :math:`T` the mean duration:

    .. math:: y(u) = \\hat y(u) + w(u)\\, r - u\\, e, \\qquad w(u) = (1 - u) e^{-5u},

    :math:`r = y_0 - \\hat y(0)` (zero up to round-off, since every candidate
    starts at :math:`y_0`, unless a demonstration goes out more than
    ``MAX_EXCURSION`` times as far as it started: its maps then scale by the
    bounded start distance of :func:`methods.start_conditioned.start_radii`
    and its candidates start short of :math:`y_0`) and :math:`e = \\hat y(1)` (the demonstrations'
    spread around the goal at their end), so the rollout starts exactly at
    :math:`X_0` and ends exactly at the goal. Near the goal, for a start with
    :math:`\\|y_0\\| < \\epsilon \\bar\\rho` (:data:`NEAR_GOAL` :math:`\\epsilon = 0.1`),
    :math:`\\hat y` is scaled by :math:`\\|y_0\\| / (\\epsilon \\bar\\rho)`: as the start
    nears the goal the min-norm map tends to a projection and the shift to a
    demonstration minus its start, neither to the goal, so without the scaling a
    start next to the goal would make a full-size excursion. With it the skill is
    continuous in the start and a start at the goal stays there.
    Time-driven; goal handling (congruence to a new goal, no mid-movement
    switch), online rollout and save/load are those of
    :class:`StartConditionedMean`.

    Parameters
    ----------
    bandwidth : float, default 0.2
        :math:`\\sigma`, relative to the mean distance of the demonstrations'
        starts from the goal. Small values follow the demonstrations that
        started nearest to the query.
    temperature : float, default 0.5
        :math:`\\tau`, relative to the mean transfer error. Large values
        ignore the transfer errors; small ones keep the candidate that
        transferred best.
    maps : sequence of str, default ("min-norm", "shift")
        Transfer maps among :data:`MAPS`.
    retime : bool, default True
        Re-time the candidates to the heaviest one's pace before blending
        (the module docstring). ``False`` averages them as they are, paces
        included: better where the skill is judged sample by sample, at a
        fixed time, rather than along its path (docs/stable-skills.md has
        both measured).
    n_align : int, default 200
        Samples of the dynamic time warping that re-times the candidates.
    n_phase : int, optional
        Phase samples of the stored curves; the first demonstration's number
        of samples by default.

    Attributes
    ----------
    curves_ : ndarray, shape (D, P, n)
        The demonstrations on the phase grid ``phase_``.
    transfer_errors_ : ndarray, shape (len(maps), D, D)
        :math:`E_{fde}`, NaN on the diagonal ``d = e``.
    pairing_scale_ : ndarray, shape (n,)
        Per-coordinate standard deviation of the demonstrations' samples,
        by which :math:`E` pairs samples (RiemannianFlow's standardization).
    phase_, goal_, start_, duration_, t_
        As in :class:`StartConditionedMean`.

    Notes
    -----
    Fitting computes ``len(maps) * D * (D - 1)`` transfer errors, each a
    pairing of ``P`` samples (about 5 ms for ``P = 1000``); a reproduction
    re-times up to ``len(maps) * D - 1`` candidates.
    """

    method: ClassVar[str] = "transfer-blend"
    _fitted_attributes: ClassVar[tuple[str, ...]] = (
        "curves_", "transfer_errors_", "pairing_scale_", "phase_", "goal_", "start_",
        "duration_", "t_",
    )
    _nan_attributes: ClassVar[tuple[str, ...]] = ("transfer_errors_",)

    def __init__(
        self,
        bandwidth: float = 0.2,
        temperature: float = 0.5,
        *,
        maps: Sequence[str] = ("min-norm", "shift"),
        retime: bool = True,
        n_align: int = 200,
        n_phase: int | None = None,
    ) -> None:
        self.bandwidth = bandwidth
        self.temperature = temperature
        self.maps = maps
        self.retime = retime
        self.n_align = n_align
        self.n_phase = n_phase

    def _check_params(self) -> None:
        positive_float(self.bandwidth, "bandwidth")
        positive_float(self.temperature, "temperature")
        if not isinstance(self.maps, (str, list, tuple)):
            # None or an iterator would pass distinct_choices, then fail or be exhausted
            raise ValueError(
                f"maps must be a list or tuple of names from {list(MAPS)}; found "
                f"{type(self.maps).__name__}"
            )
        distinct_choices(self.maps, MAPS, "maps")
        boolean(self.retime, "retime")
        positive_int(self.n_align, "n_align", minimum=2, maximum=MAX_ALIGN,
                     remedy="dynamic time warping holds n_align**2 costs, 2 GiB at the "
                     "largest")
        check_n_phase(self.n_phase)

    def fit(self, demos: Demonstration | Sequence[Demonstration]) -> TransferBlend:
        """Store the demonstrations and their leave-one-out transfer errors.

        Raises
        ------
        ValueError
            On bad hyper-parameters, mixed matrix sizes, or a demonstration
            that starts at the goal (it has no start direction to transfer).
        """
        self._check_params()
        data = phase_curves(demos, self.n_phase)
        refuse_starts_at_goal(data.curves, "transfer onto a new start")
        self.curves_, self.phase_ = data.curves, data.phase
        spread = self.curves_.reshape(-1, self.curves_.shape[2]).std(axis=0)
        self.pairing_scale_ = np.where(spread > 0, spread, 1.0)
        self.transfer_errors_ = self._transfer_errors()
        self._store(data)
        return self

    def _transfer_errors(self) -> NDArray[np.float64]:
        curves, phase = self.curves_, self.phase_
        n_demos = len(curves)
        errors = np.full((len(self.maps), n_demos, n_demos), np.nan)
        radii = start_radii(curves)
        for f, kind in enumerate(self.maps):
            for d in range(n_demos):
                for e in range(n_demos):
                    if d != e:
                        carried = _end_corrected(
                            transfer(curves[d], curves[e][0], phase, kind, radius=radii[d]),
                            phase)
                        errors[f, d, e] = time_tolerant_error(curves[e], carried,
                                                              self.pairing_scale_)
        return errors

    def _check_model_arrays(self, p: int, n: int) -> None:
        curves = check_curves(self.curves_, p, n)
        refuse_starts_at_goal(curves, "transfer onto a new start")
        n_demos = curves.shape[0]
        errors = np.asarray(self.transfer_errors_)
        shape = (len(list(self.maps)), n_demos, n_demos)
        off = ~np.eye(n_demos, dtype=bool)
        if errors.shape != shape or not np.all(np.isfinite(errors[:, off])) or np.any(
            errors[:, off] < 0
        ):
            raise ValueError(
                f"transfer_errors_ must have shape {shape} with finite non-negative entries "
                f"off the diagonal; found shape {errors.shape}"
            )
        scale = np.asarray(self.pairing_scale_)
        if scale.shape != (n,) or not np.all(np.isfinite(scale)) or np.any(scale <= 0):
            raise ValueError(
                f"pairing_scale_ must hold {n} positive finite numbers; found {scale.shape}"
            )

    def _derive(self) -> None:
        super()._derive()
        self._cache: tuple[Any, NDArray[np.float64]] | None = None

    # ------------------------------------------------------------------ the blend

    def weights(self, y0: NDArray[np.float64]) -> NDArray[np.float64]:
        """The candidates' weights :math:`w_{fd}` for a whitened start ``y0``.

        Returns
        -------
        ndarray, shape (len(maps), D)
            Non-negative, summing to 1.
        """
        starts = self.curves_[:, 0]
        radius = self._start_radius()
        log_near = -0.5 * (np.linalg.norm(starts - y0, axis=1) / (self.bandwidth * radius)) ** 2
        errors = np.asarray(self.transfer_errors_)
        n_demos = len(starts)
        if n_demos == 1:
            reliability = np.zeros((errors.shape[0], 1))
        else:
            others = np.where(np.eye(n_demos, dtype=bool), -np.inf, log_near[None, :])
            k = np.exp(others - others.max(axis=1, keepdims=True))
            k /= k.sum(axis=1, keepdims=True)
            reliability = np.einsum("fde,de->fd", np.nan_to_num(errors), k)
        spread = reliability - reliability.min()
        # errors that differ by round-off only (every map exact) must not weigh
        if spread.max() > 1e-9 * radius:
            penalty = spread / (self.temperature * reliability.mean())
        else:
            penalty = np.zeros_like(reliability)
        log_w = log_near[None, :] - penalty
        w = np.exp(log_w - log_w.max())
        return w / w.sum()

    def blend(self, y0: NDArray[np.float64]) -> NDArray[np.float64]:
        """:math:`\\hat y` on the phase grid ``phase_`` for the whitened start ``y0``: (P, n)."""
        key = (np.asarray(y0).tobytes(), self._state_key())
        if self._cache is not None and self._cache[0] == key:
            return self._cache[1]
        radius = self._start_radius()
        # the goal matrix itself has a whitened log of ~1e-16, not 0
        if np.linalg.norm(y0) < 1e-12:
            out = np.zeros_like(self.curves_[0])
        else:
            w = self.weights(y0)
            kinds = list(self.maps)
            keep = np.argwhere(w >= _NEGLIGIBLE * w.max())
            weights = np.array([w[f, d] for f, d in keep])
            radii = start_radii(self.curves_)
            candidates = [transfer(self.curves_[d], y0, self.phase_, kinds[f], radius=radii[d])
                          for f, d in keep]
            top = int(np.argmax(weights))
            others = [k for k in range(len(candidates)) if k != top]
            if self.retime and others:
                retimed = retime_many(candidates[top], np.stack([candidates[k] for k in others]),
                                      self.phase_, n_align=self.n_align)
                for k, c in zip(others, retimed):
                    candidates[k] = c
            out = sum(wk * c for wk, c in zip(weights, candidates)) / weights.sum()
            out = out * min(1.0, float(np.linalg.norm(y0)) / (NEAR_GOAL * radius))
        self._cache = (key, out)
        return out

    def _start_radius(self) -> float:
        """:math:`\\bar\\rho`, the mean distance of the demonstrations' starts from the goal."""
        return float(np.mean(np.linalg.norm(self.curves_[:, 0], axis=1)))

    def _state_key(self) -> tuple[Any, ...]:
        return (np.asarray(self.curves_).tobytes(), np.asarray(self.transfer_errors_).tobytes(),
                np.asarray(self.phase_).tobytes(), self.bandwidth, self.temperature,
                tuple(self.maps), self.retime, self.n_align)

    def _curve(self, y0: NDArray[np.float64], u: NDArray[np.float64]) -> NDArray[np.float64]:
        blend = self.blend(y0)
        fade = (1.0 - u) * np.exp(-5.0 * u)
        return self._at(u, blend) + fade[:, None] * (y0 - blend[0]) - u[:, None] * blend[-1]


def _end_corrected(curve: NDArray[np.float64], phase: NDArray[np.float64]) -> NDArray[np.float64]:
    """``curve`` minus ``phase`` times its last sample: it ends exactly at the goal."""
    return curve - np.outer(phase, curve[-1])


register("transfer-blend", TransferBlend, label="Transfer blend")
