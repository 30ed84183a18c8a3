"""A start-conditioned mean skill: the demonstrations' mean, regressed on the start.

In whitened Mandel coordinates at the goal :math:`G`,
:math:`y = vec(\\mathrm{logm}(G^{-1/2} X G^{-1/2}))`, the demonstrations
:math:`y_d(u)` (on a common phase :math:`u = (t - t_0) / T_d \\in [0, 1]`)
are modelled as their mean plus a linear function of their start's
deviation, fitted at every phase by ridge regression across demonstrations
(the conditional mean of a Gaussian over whole trajectories given the first
sample, as a ProMP conditioned on its start, with the sample covariance
shrunk towards a multiple of the identity):

.. math::

    \\hat y(u) = \\bar y(u) + B(u)\\, \\delta, \\qquad \\delta = y_0 - \\bar y(0),
    \\qquad B(u) = C(u) \\big(S + \\lambda \\tfrac{\\mathrm{tr} S}{n} I\\big)^{-1},

with :math:`C(u) = \\frac1D \\sum_d (y_d(u) - \\bar y(u)) \\delta_d^T` and
:math:`S = \\frac1D \\sum_d \\delta_d \\delta_d^T`. A new start moves the
whole skill by what the demonstrations say a start's offset does at each
phase, which is what generalizes to an unseen start (docs/stable-skills.md);
the shrinkage :math:`\\lambda` keeps a model of 3 or 4 demonstrations from
interpolating them exactly (which would be memorization). The output is
:math:`X = G^{1/2} \\mathrm{expm}(mat(y)) G^{1/2}`, SPD by construction.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any, ClassVar, NamedTuple

import numpy as np
from numpy.typing import ArrayLike, NDArray

from methods.base import GoalSwitchingNotSupported, Policy, as_demonstrations
from methods.registry import register
from spd_envs import Demonstration
from spd_envs._validation import positive_float
from spd_envs.demonstration import check_times
from spd_envs.geometry.kernels import positive_definite, sqrt_invsqrt, whitened_exp, whitened_log
from spd_envs.geometry.spd2 import _CANCELLATION
from spd_envs.manifold import check_spd, frechet_mean

__all__ = ["COINCIDE_RTOL", "MAX_EXCURSION", "PhaseCurves", "StartConditionedMean",
           "check_curves", "check_n_phase", "check_output", "phase_curves",
           "refuse_starts_at_goal", "start_radii"]

#: Starts whose RMS distance from their mean is at most this fraction of the
#: data's RMS size (both in whitened coordinates) coincide: their spread is
#: round-off, and the start regression is zero.
COINCIDE_RTOL = 1e-8
#: How far a demonstration may go beyond its start's distance from the goal,
#: as a factor, before the maps that carry it onto a new start stop scaling
#: its excursion with that distance (:func:`start_radii`).
MAX_EXCURSION = 10.0
#: Largest whitened logarithm a stored curve may hold: log of the largest float.
MAX_LOG = float(np.log(np.finfo(float).max))
#: A start nearer the goal than this fraction of its demonstration's excursion
#: has a direction made of round-off: such a demonstration is refused.
_DIRECTION_RTOL = 1e-8


class StartConditionedMean(Policy):
    """The demonstrations' mean trajectory, shifted by a ridge regression on the start.

    Reproduction from a start :math:`X_0` on the times ``t``: with
    :math:`u = \\min((t - t_0) / T, 1)` and :math:`T` the mean duration,

    .. math::

        y(u) = \\bar y(u) + B(u) \\delta + w(u)\\, r - u\\, e, \\qquad
        w(u) = (1 - u)\\, e^{-5 u},

    where :math:`r = y_0 - \\bar y(0) - B(0) \\delta` (what the shrunk
    regression misses of the start) fades within the first fifth of the
    movement, so the rollout starts exactly at :math:`X_0`, and :math:`e =
    \\bar y(1) + B(1) \\delta` (the demonstrations' spread around the goal at
    their end) is removed linearly, so it ends exactly at the goal and stays
    there. The skill is time-driven (a phase, not a state feedback).

    Parameters
    ----------
    shrinkage : float, default 1.0
        :math:`\\lambda`. Large values give :math:`B \\to 0` (the mean
        trajectory from every start, plus the fading start term); small
        values interpolate the demonstrations.
    n_phase : int, optional
        Phase samples of the stored model; the first demonstration's number
        of samples by default.

    Attributes
    ----------
    mean_ : ndarray, shape (P, n)
        :math:`\\bar y` on the phase grid ``phase_``.
    regression_ : ndarray, shape (P, n, n)
        :math:`B`.
    phase_ : ndarray, shape (P,)
    goal_, start_ : ndarray, shape (m, m)
        Fréchet means of the last and first samples.
    duration_ : float
        :math:`T`, the mean duration of the demonstrations.
    t_ : ndarray
        The first demonstration's times, the default grid of :meth:`reproduce`.

    Notes
    -----
    A new goal :math:`G'` (``goal``, ``reset(goal=...)``) carries the skill
    by the congruence :math:`X \\mapsto G'^{1/2} G^{-1/2} X G^{-1/2} G'^{1/2}`
    (same shape relative to the goal), as :class:`methods.SDSRM` does; a
    switch during the movement is not supported.
    """

    method: ClassVar[str] = "start-conditioned"
    _fitted_attributes: ClassVar[tuple[str, ...]] = (
        "mean_", "regression_", "phase_", "goal_", "start_", "duration_", "t_",
    )

    def __init__(self, shrinkage: float = 1.0, *, n_phase: int | None = None) -> None:
        self.shrinkage = shrinkage
        self.n_phase = n_phase

    def _check_params(self) -> None:
        positive_float(self.shrinkage, "shrinkage")
        check_n_phase(self.n_phase)

    def fit(self, demos: Demonstration | Sequence[Demonstration]) -> StartConditionedMean:
        """Learn the mean and the start regression from one demonstration or several.

        With one demonstration, or starts that all coincide, :math:`B = 0`:
        starts coincide when their RMS distance from their mean is at most
        :data:`COINCIDE_RTOL` times the RMS norm of the demonstrations'
        samples (round-off is not spread).

        Raises
        ------
        ValueError
            On bad hyper-parameters or mixed matrix sizes.
        """
        self._check_params()
        data = phase_curves(demos, self.n_phase)
        Y = data.curves
        mean = Y.mean(axis=0)
        dev = Y - mean
        delta = dev[:, 0]
        n = Y.shape[2]
        scatter = delta.T @ delta / len(Y)
        level = np.trace(scatter) / n
        size = float(np.sqrt(np.mean(np.sum(Y**2, axis=2))))
        if np.sqrt(n * level) > COINCIDE_RTOL * size:
            cross = np.einsum("dpi,dj->pij", dev, delta) / len(Y)
            regression = cross @ np.linalg.inv(scatter + self.shrinkage * level * np.eye(n))
        else:
            regression = np.zeros((len(data.phase), n, n))
        self.mean_, self.regression_ = mean, regression
        self._store(data)
        return self

    def _store(self, data: PhaseCurves) -> None:
        """Keep what every model on the phase grid keeps, then derive the rest."""
        self.phase_, self.goal_, self.start_ = data.phase, data.goal, data.start
        self.duration_, self.t_ = data.duration, data.t
        self._derive()

    def _restore(self) -> None:
        self._check_params()
        goal = check_spd(self.goal_, "goal_")
        m = goal.shape[-1]
        n = m * (m + 1) // 2
        if goal.shape != (m, m) or check_spd(self.start_, "start_").shape != (m, m):
            raise ValueError(f"goal_ and start_ must have shape (m, m); found {goal.shape}")
        phase = np.asarray(self.phase_, dtype=np.float64)
        p = phase.shape[0] if phase.ndim == 1 else -1
        if p < 2 or phase[0] != 0.0 or phase[-1] != 1.0 or not np.all(np.diff(phase) > 0):
            raise ValueError("phase_ must increase strictly from 0 to 1")
        self._check_model_arrays(p, n)
        positive_float(self.duration_, "duration_")
        check_times(self.t_, "t_")
        self._derive()

    def _check_model_arrays(self, p: int, n: int) -> None:
        """Validate the fitted arrays of the model for ``p`` phases and ``n`` coordinates."""
        for name, shape in (("mean_", (p, n)), ("regression_", (p, n, n))):
            arr = np.asarray(getattr(self, name))
            if arr.shape != shape or not np.all(np.isfinite(arr)):
                raise ValueError(
                    f"{name} must be a finite array of shape {shape}; found {arr.shape}"
                )
        check_curves(np.asarray(self.mean_)[None], p, n, "mean_")

    def _derive(self) -> None:
        self._m = self.goal_.shape[-1]
        self._roots = sqrt_invsqrt(self.goal_, "goal_")
        self._online: dict[str, Any] | None = None

    # ------------------------------------------------------------------ reproduction

    def _spd(self, value: ArrayLike, name: str) -> NDArray[np.float64]:
        m = self._m
        if np.shape(value) != (m, m):
            raise ValueError(
                f"{name} must have shape ({m}, {m}), matching the demonstrations; "
                f"found shape {np.shape(value)}"
            )
        return check_spd(value, name)

    def _at(self, u: NDArray[np.float64], table: NDArray[np.float64]) -> NDArray[np.float64]:
        flat = table.reshape(table.shape[0], -1)
        out = np.stack([np.interp(u, self.phase_, flat[:, i]) for i in range(flat.shape[1])], 1)
        return out.reshape((u.size,) + table.shape[1:])

    def _curve(self, y0: NDArray[np.float64], u: NDArray[np.float64]) -> NDArray[np.float64]:
        delta = y0 - self.mean_[0]
        r = y0 - self.mean_[0] - self.regression_[0] @ delta
        e = self.mean_[-1] + self.regression_[-1] @ delta
        y = self._at(u, self.mean_) + self._at(u, self.regression_) @ delta
        w = (1.0 - u) * np.exp(-5.0 * u)
        return y + w[:, None] * r - u[:, None] * e

    def reproduce(
        self,
        t: ArrayLike | None = None,
        *,
        start: ArrayLike | None = None,
        goal: ArrayLike | None = None,
        goal_switch: tuple[float, ArrayLike] | None = None,
    ) -> NDArray[np.float64]:
        """The skill from ``start`` on the times ``t`` (class docstring), shape (T, m, m).

        Parameters
        ----------
        t : array_like, optional
            Strictly increasing times; ``t_`` by default. Only ``t - t[0]`` matters.
        start : array_like, shape (m, m), optional
            ``start_`` by default.
        goal : array_like, shape (m, m), optional
            The goal (class Notes); ``goal_`` by default.
        goal_switch
            Not supported (:class:`~methods.GoalSwitchingNotSupported`).

        Raises
        ------
        ValueError
            If the skill from ``start`` is not a finite SPD matrix at every
            time (a start so far from the demonstrations that the model's
            extrapolation overflows).
        """
        self._check_fitted()
        if goal_switch is not None:
            self._refuse_goal_switching("reproduce(goal_switch=...)")
        grid = self.t_ if t is None else check_times(t, "t")
        x0 = self.start_ if start is None else self._spd(start, "start")
        root, inv_root = self._goal_roots(goal)
        u = np.minimum((grid - grid[0]) / self.duration_, 1.0)
        y = self._curve(whitened_log(inv_root, x0[None])[0], u)
        with np.errstate(over="ignore", invalid="ignore"):
            X = whitened_exp(root, y)
        return check_output(X, type(self).__name__)

    def _refuse_goal_switching(self, what: str) -> None:
        raise GoalSwitchingNotSupported(
            f"{type(self).__name__} cannot switch its goal during a movement, so {what} is "
            "not available (a time-indexed skill has no attractor to move; "
            "supports_goal_switching is False); pass goal=... for the whole movement, or use "
            "methods.SDSRM or methods.SPDDMP"
        )

    def _goal_roots(self, goal: ArrayLike | None) -> tuple[NDArray, NDArray]:
        return self._roots if goal is None else sqrt_invsqrt(self._spd(goal, "goal"), "goal")

    # ------------------------------------------------------------------ online

    def reset(
        self, *, dt: float, goal: ArrayLike | None = None, start: ArrayLike | None = None
    ) -> None:
        """Start an online rollout: :meth:`act` returns ``reproduce(dt * arange(T), ...)``."""
        self._check_fitted()
        dt = positive_float(dt, "dt")
        root, inv_root = self._goal_roots(goal)
        x0 = self.start_ if start is None else self._spd(start, "start")
        self._online = {"dt": dt, "k": 0, "root": root,
                        "y0": whitened_log(inv_root, x0[None])[0]}

    def act(self, observation: ArrayLike | None = None) -> NDArray[np.float64]:
        """The matrix of the current control period; ``observation`` is ignored."""
        self._check_fitted()
        state = self._online
        if state is None:
            raise RuntimeError("call reset(dt=...) before act")
        u = np.array([min(state["k"] * state["dt"] / self.duration_, 1.0)])
        state["k"] += 1
        y = self._curve(state["y0"], u)
        with np.errstate(over="ignore", invalid="ignore"):
            X = whitened_exp(state["root"], y)
        return check_output(X, type(self).__name__)[0]


class PhaseCurves(NamedTuple):
    """Demonstrations in whitened coordinates at their mean goal, on one phase grid."""

    curves: NDArray[np.float64]
    """shape (D, P, n): demonstration d at phase ``phase[p]``."""
    phase: NDArray[np.float64]
    """shape (P,), from 0 to 1."""
    goal: NDArray[np.float64]
    """Fréchet mean of the last samples."""
    start: NDArray[np.float64]
    """Fréchet mean of the first samples."""
    duration: float
    """Mean duration of the demonstrations."""
    t: NDArray[np.float64]
    """The first demonstration's times."""


def check_n_phase(n_phase: Any) -> None:
    """Refuse an ``n_phase`` that is neither None nor an integer >= 2."""
    if n_phase is not None and (
        isinstance(n_phase, bool) or not isinstance(n_phase, (int, np.integer)) or n_phase < 2
    ):
        raise ValueError(f"n_phase must be None or an integer >= 2; found {n_phase!r}")


def phase_curves(
    demos: Demonstration | Sequence[Demonstration], n_phase: int | None
) -> PhaseCurves:
    """The demonstrations as :math:`y_d(u)` at their mean goal :math:`G`.

    :math:`y = vec(\\mathrm{logm}(G^{-1/2} X G^{-1/2}))` at the phase
    :math:`u = (t - t_0) / T_d`, linearly interpolated on ``n_phase`` phases
    from 0 to 1 (the first demonstration's number of samples for None).
    """
    items = as_demonstrations(demos, min_samples=2)
    _check_phase_memory(n_phase, items)
    goal = frechet_mean(np.stack([d.X[-1] for d in items]))
    start = frechet_mean(np.stack([d.X[0] for d in items]))
    _, inv_root = sqrt_invsqrt(goal, "goal")
    phase = np.linspace(0.0, 1.0, items[0].n_samples if n_phase is None else int(n_phase))
    curves = []
    for d in items:
        u = (d.t - d.t[0]) / (d.t[-1] - d.t[0])
        y = whitened_log(inv_root, d.X)
        curves.append(np.stack([np.interp(phase, u, y[:, i]) for i in range(y.shape[1])], 1))
    return PhaseCurves(np.stack(curves), phase, goal, start,
                       float(np.mean([d.t[-1] - d.t[0] for d in items])), np.array(items[0].t))


#: Largest memory, in bytes, of the curves a model on the phase grid stores and fits with.
PHASE_MEMORY_LIMIT = 4 * 2**30


def _check_phase_memory(n_phase: int | None, items: Sequence[Demonstration]) -> None:
    """Refuse an ``n_phase`` whose curves would need more than :data:`PHASE_MEMORY_LIMIT`.

    The fit holds the ``D`` curves, their deviations and the per-phase
    regression, about :math:`8 P (3 D n + n^2)` bytes for ``n`` coordinates.
    """
    if n_phase is None:
        return
    m = items[0].dim
    n = m * (m + 1) // 2
    need = 8 * int(n_phase) * (3 * len(items) * n + n * n)
    if need > PHASE_MEMORY_LIMIT:
        fits = PHASE_MEMORY_LIMIT // (8 * (3 * len(items) * n + n * n))
        raise ValueError(
            f"n_phase = {n_phase} would need {need / 2**30:.3g} GiB for the curves on the "
            f"phase grid, more than the {PHASE_MEMORY_LIMIT / 2**30:g} GiB limit "
            f"(methods.start_conditioned.PHASE_MEMORY_LIMIT); use n_phase <= {fits} (the "
            "default, None, is the first demonstration's number of samples)"
        )


def check_curves(curves: Any, p: int, n: int, name: str = "curves_") -> NDArray[np.float64]:
    """``curves`` as a finite array of shape ``(D, p, n)``, or a ValueError naming ``name``.

    Its entries are whitened logarithms: beyond :data:`MAX_LOG` in magnitude
    their exponential overflows, so no demonstration could have given them.
    """
    arr = np.asarray(curves)
    if arr.ndim != 3 or arr.shape[1:] != (p, n) or not np.all(np.isfinite(arr)):
        raise ValueError(
            f"{name} must be a finite array of shape (D, {p}, {n}); found {arr.shape}"
        )
    largest = float(np.abs(arr).max()) if arr.size else 0.0
    if largest > MAX_LOG:
        raise ValueError(
            f"{name} must hold whitened logarithms, at most {MAX_LOG:.0f} in magnitude; "
            f"found {largest:.3g}"
        )
    return arr


def refuse_starts_at_goal(curves: NDArray[np.float64], use: str) -> None:
    """Raise if a demonstration starts at the goal: it has no start direction to ``use``.

    A start is at the goal when its distance from it is below ``1e-12`` or
    below ``1e-8`` times the demonstration's excursion
    :math:`\\max_u \\|y_d(u)\\|` (its direction is then round-off).
    """
    for k, c in enumerate(curves):
        radius = float(np.linalg.norm(c[0]))
        excursion = float(np.linalg.norm(c, axis=1).max())
        if radius < 1e-12 or radius <= _DIRECTION_RTOL * excursion:
            raise ValueError(
                f"demos[{k}] starts at the demonstrations' mean goal (distance {radius:.3g} "
                f"for an excursion of {excursion:.3g}, whitened), so it has no start "
                f"direction to {use}; drop it or use methods.StartConditionedMean"
            )


def start_radii(curves: NDArray[np.float64]) -> NDArray[np.float64]:
    """The start distances the maps scale by: :math:`\\rho_d = \\max(\\|y_d(0)\\|, E_d / K)`.

    :math:`E_d = \\max_u \\|y_d(u)\\|` is the demonstration's excursion and
    :math:`K` = :data:`MAX_EXCURSION`. Carrying a demonstration onto a start
    :math:`y_0` scales it by about :math:`\\|y_0\\| / \\rho_d`; for a
    demonstration that starts near the goal and goes far out, the plain
    :math:`\\|y_d(0)\\|` would multiply its excursion without bound (to
    matrices that are not finite or not SPD). With :math:`\\rho_d` the carried
    excursion stays below :math:`K \\|y_0\\|`; the carried curve then starts
    short of :math:`y_0`, which the blends' fading start term makes up.
    Every packaged dataset has :math:`E_d < 6 \\|y_d(0)\\|`, so there
    :math:`\\rho_d = \\|y_d(0)\\|`. Shape (D,).
    """
    curves = np.asarray(curves)
    norms = np.linalg.norm(curves, axis=2)
    return np.maximum(norms[:, 0], norms.max(axis=1) / MAX_EXCURSION)


def check_output(X: NDArray[np.float64], method: str) -> NDArray[np.float64]:
    """``X`` if every matrix is finite and SPD, else a ValueError naming the start.

    The models are SPD by construction; only an extrapolation so far that the
    matrix exponential overflows (or underflows to a singular matrix) fails.
    ``X`` is symmetric by construction too (a congruence of a matrix function),
    so only finiteness and the sign of the eigenvalues are tested.
    """
    if X.shape[-1] == 2 and _clearly_positive_definite(X):
        return X
    ok = np.all(np.isfinite(X), axis=(-2, -1))
    if not np.all(ok):
        safe = np.where(ok[..., None, None], X, 1.0)
        ok = ok & positive_definite(safe)
    else:
        ok = positive_definite(X)
    if not np.all(ok):
        k = int(np.argmin(np.reshape(ok, -1)))
        raise ValueError(
            f"{method}'s skill from this start is not a finite SPD matrix (sample {k} of "
            f"{np.size(ok)}): the start is too far from the demonstrations' starts for the "
            "model to extrapolate; use a start nearer the demonstrations' or add a "
            "demonstration that starts near it"
        )
    return X


def _clearly_positive_definite(X: NDArray[np.float64]) -> bool:
    """Whether every symmetric 2x2 ``X`` passes Sylvester's criterion with room to spare.

    ``a > 0`` and ``a d - b^2`` positive with fewer bits cancelled than where
    :func:`spd_envs.geometry.spd2.positive_definite` corrects the determinant,
    on entries it does not rescale (``2**-400 < max < 2**400``): that test then
    computes the same determinant and accepts them too (NaN and inf fail here).
    A fifth of its cost; anything else goes to it.
    """
    a, b, d = X[..., 0, 0], X[..., 0, 1], X[..., 1, 1]
    with np.errstate(over="ignore", invalid="ignore"):  # inf and NaN fail the test
        p = a * d
        # p > 2**-800 puts max(a, d) above 2**-400
        ok = (a > 0.0) & (p > 2.0**-800) & (p - b * b > _CANCELLATION * p)
    ok &= (a < 2.0**400) & (d < 2.0**400) & (np.abs(b) < 2.0**400)
    return bool(np.all(ok))


register("start-conditioned", StartConditionedMean, label="Start-conditioned mean")
