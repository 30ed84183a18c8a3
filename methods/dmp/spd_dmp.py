"""Geometry-aware dynamic movement primitives for SPD matrices (SPD-DMP).

The formulation of Section III of Abu-Dakka & Kyrki, "Geometry-aware Dynamic
Movement Primitives", ICRA 2020, with the conventions and departures from the
paper's text of ``docs/conventions.md``. As movement_primitives builds its Cartesian DMP from the
Euclidean one, the transformation system, canonical system and forcing term
stay those of Ijspeert et al. (2013); the difference of two states becomes the
transported Log map and the position update the Exp map:

.. math::

    \\tau \\dot z &= \\alpha_z\\big(\\beta_z\\, vec(B_{X \\to X_1}(\\mathrm{Log}_X(g)))
        - z\\big) + \\mathcal{F}(x), \\\\
    X(t + \\delta t) &= \\mathrm{Exp}_{X(t)}\\big(B_{X_1 \\to X(t)}(mat(z))\\,
        \\delta t / \\tau\\big), \\\\
    \\tau \\dot x &= -\\alpha_x x, \\qquad
    \\tau \\dot g = \\alpha_g \\mathrm{Log}_g(g_{new}),

eqs. (3), (12)-(15) and (17) of the paper, with the scaled velocity :math:`z` as state
(docs/conventions.md, "State velocity") and
:math:`\\mathcal{F}(x) = \\sum_i W_i \\Psi_i(x) / \\sum_i \\Psi_i(x)\\, x`
(eq. (14), unscaled: "Forcing term scaling"). The numerics are free functions in
:mod:`methods.dmp.numerics`.
"""

from __future__ import annotations

import functools
import math
import os
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any, ClassVar

import numpy as np
from numpy.typing import ArrayLike, NDArray

from methods.base import Policy, as_demonstrations
from methods.dmp import compiled_rollout
from methods.dmp import numerics as nx
from methods.dmp.checks import check_matrix, dmp_gains, online_arguments, rollout_arguments
from methods.registry import register
from spd_envs import Demonstration
from spd_envs._validation import boolean, positive_float, real_array
from spd_envs.demonstration import check_times
from spd_envs.geometry import kernels
from spd_envs.geometry.kernels import geodesic_at, geodesic_factors, sqrt_invsqrt
from spd_envs.manifold import check_spd, congruence_matrix, frechet_mean

__all__ = ["SPDDMP"]


class SPDDMP(Policy):
    """Geometry-aware DMP for SPD-matrix-valued skills (Abu-Dakka & Kyrki 2020).

    Velocities of the demonstrations are Log maps between consecutive samples,
    transported to the tangent space at the first sample :math:`X_1` and
    vectorized with Mandel's notation; the forcing term is regressed there by
    ridge regression on ``n_basis`` normalized radial basis functions of the
    phase; reproduction integrates the transformation system by the Exp map
    (see the module docstring for the equations).

    Parameters
    ----------
    n_basis : int
        Number N of radial basis functions of the forcing term. Default 50:
        mean Log-Euclidean error about 4e-6 on the paper's demonstration.
    alpha_z : float
        Gain of the transformation system. Default 64: with
        :math:`\\tau` the movement duration, the critically damped attractor
        has a time constant :math:`2\\tau / \\alpha_z` (1/32 of the movement),
        fast enough to settle on a goal switched at mid-movement before the
        end (docs/conventions.md, "Gains"). The Euler integration is stable for
        :math:`\\delta t / \\tau \\le 1.657 / \\alpha_z`
        (:func:`~methods.dmp.numerics.max_stable_step`), i.e. at least 40
        samples per :math:`\\tau` with the default; a coarser grid gives a
        :class:`~methods.StepSizeWarning`.
    beta_z : float, optional
        Second gain; ``alpha_z / 4`` (critical damping) when None.
    alpha_x : float
        Decay rate of the phase :math:`x = \\exp(-\\alpha_x t / \\tau)`.
        Default 4: the phase is :math:`e^{-4} \\approx 0.018` at the end.
    alpha_g : float
        Gain of the goal filter (docs/conventions.md, "Goal filter"), time
        constant :math:`\\tau / \\alpha_g`.
        Default 50 (as in the authors' code): on the paper's
        demonstration (:math:`\\tau` = 3.99 s, 400 samples) the filter covers
        12.5 % of the remaining way per sample, 98 % within 0.3 s.
    whiten : bool
        Express tangent vectors at :math:`X_1` in whitened Mandel coordinates
        :math:`vec(X_1^{-1/2} V X_1^{-1/2})` ("Whitened tangent coordinates") instead of the paper's
        :math:`vec(V)`. The weights change by a linear map; the ridge
        regression is equivariant under it, so both give the same profile up
        to round-off. Default False (the paper).
    regularization : float
        Ridge coefficient :math:`\\lambda \\ge 0` of the weight regression.

    Attributes
    ----------
    weights_ : ndarray, shape (n_basis, n)
        Forcing-term weights, in the coordinates chosen by ``whiten``.
    base_ : ndarray, shape (m, m)
        :math:`X_1`, the point whose tangent space holds velocities and
        forcing terms: the first sample, or the Fréchet mean of the first
        samples of several demonstrations.
    start_, goal_ : ndarray, shape (m, m)
        Default start and goal: the first and last samples (Fréchet means
        over several demonstrations).
    t_ : ndarray, shape (T,)
        Times of the first demonstration, the default time grid.
    tau_ : float
        Duration of the first demonstration, the default :math:`\\tau`.

    The fitted attributes are the model's state: what is assigned to them
    (or changed in place), and the hyper-parameters as they are now, is what
    :meth:`reproduce` and :meth:`reset` run, after validation (a wrong
    shape, a non-finite or complex value or a matrix that is not SPD is a
    :class:`ValueError` naming the attribute). A change after :meth:`reset`
    makes the next :meth:`act` raise :class:`RuntimeError`: call
    :meth:`reset` again.

    Notes
    -----
    Fitting uses forward differences consistent with the integrator ("Discretization"):
    with :math:`z_0 = 0` and :math:`z_{l+1} = \\tau\\, vec(B_{X_l \\to X_1}
    (\\mathrm{Log}_{X_l}(X_{l+1}))) / \\delta t_l`, the semi-implicit Euler step
    of the reproduction returns the demonstration exactly when the forcing
    term matches its targets, so the error left is that of the basis.
    The phase is the exact exponential in both ("Phase"). The step updates the
    scaled velocity first and moves the matrix with the new one, as
    movement_primitives' Euler step does; starting from rest is then part
    of the first target rather than an assumption on the demonstration.

    With :math:`\\tau` the movement duration (the paper's choice), the default
    ``alpha_z`` is larger than the usual 25: with 25 the attractor needs more
    than the remaining half of the movement to settle on a switched goal
    (end distance 0.06 instead of 6e-4 in experiment 2).

    The forcing term is not scaled by the goal distance ("Forcing term scaling"): the scaling of
    the authors' later code divides by the Mandel components of
    :math:`\\mathrm{Log}_{X_1}(X_g)`, and for the paper's 90-degree rotation
    the off-diagonal component is exactly zero.
    """

    method: ClassVar[str] = "spd_dmp"
    supports_goal_switching: ClassVar[bool] = True
    _fitted_attributes: ClassVar[tuple[str, ...]] = (
        "weights_",
        "base_",
        "start_",
        "goal_",
        "t_",
        "tau_",
    )

    def __init__(
        self,
        n_basis: int = 50,
        *,
        alpha_z: float = 64.0,
        beta_z: float | None = None,
        alpha_x: float = 4.0,
        alpha_g: float = 50.0,
        whiten: bool = False,
        regularization: float = 1e-10,
    ) -> None:
        self.n_basis = n_basis
        self.alpha_z = alpha_z
        self.beta_z = beta_z
        self.alpha_x = alpha_x
        self.alpha_g = alpha_g
        self.whiten = whiten
        self.regularization = regularization

    # ------------------------------------------------------------------ parameters

    def _gains(self) -> tuple[int, float, float, float, float, float]:
        """Validated ``(n_basis, alpha_z, beta_z, alpha_x, alpha_g, regularization)``."""
        gains = dmp_gains(self)
        boolean(self.whiten, "whiten")
        return gains

    # ------------------------------------------------------------------ learning

    def fit(self, demos: Demonstration | Sequence[Demonstration]) -> SPDDMP:
        """Learn the forcing term from one demonstration or several.

        Several demonstrations share one tangent space, at the Fréchet mean of
        their first samples; their forcing-term targets (each with its own
        duration as :math:`\\tau` and its own last sample as goal) are
        regressed jointly. The default start and goal are the Fréchet means
        of the first and last samples.

        Parameters
        ----------
        demos : Demonstration or sequence of Demonstration
            At least 3 samples each, all of the same matrix size.

        Returns
        -------
        self

        Raises
        ------
        ValueError
            On invalid hyper-parameters, fewer than 3 samples, mixed matrix
            sizes, non-increasing times or a sample that is not SPD (its index
            is given). Nothing is fitted when it raises.
        """
        gains = self._gains()
        n_basis, alpha_z, beta_z, alpha_x, _, reg = gains
        items = as_demonstrations(demos, min_samples=3)
        _check_fit_memory(n_basis, sum(demo.n_samples - 1 for demo in items))
        # Demonstration validated times and samples when it was built
        # (finite, increasing, SPD with the offending index named).
        samples = [(demo.t, demo.X) for demo in items]
        if len(samples) == 1:
            base, goal = samples[0][1][0], samples[0][1][-1]
        else:
            base = frechet_mean(np.stack([x[0] for _, x in samples]))
            goal = frechet_mean(np.stack([x[-1] for _, x in samples]))
        root, inv_root = sqrt_invsqrt(base, "base")
        centers, widths = _basis(n_basis, alpha_x)
        features, targets = [], []
        for t, x in samples:
            tau = t[-1] - t[0]
            y = nx.to_frame(x, inv_root)
            targets.append(
                nx.forcing_targets(y, t, y[-1], tau=tau, alpha_z=alpha_z, beta_z=beta_z)
            )
            phases = nx.phase(t[:-1], tau=tau, alpha_x=alpha_x, t0=t[0])
            features.append(nx.forcing_features(phases, centers, widths))
        target = np.concatenate(targets)
        coords = kernels.congruence_matrix(root)
        if not self.whiten:
            target = target @ coords.T
        weights = nx.ridge_weights(np.concatenate(features), target, reg)
        if not np.isfinite(weights).all():
            raise ValueError(
                "the forcing-term regression gave non-finite weights; increase "
                "regularization, or reduce n_basis or alpha_x"
            )
        self.weights_ = weights
        self.base_ = np.array(base)
        self.start_ = np.array(base)
        self.goal_ = np.array(goal)
        self.t_ = samples[0][0].copy()
        self.tau_ = float(samples[0][0][-1] - samples[0][0][0])
        self._online = None
        self._cache = self._build_model(gains, (root, inv_root, coords, centers, widths))
        return self

    def _restore(self) -> None:
        """Validate the attributes read by :meth:`load` (and derive the rest)."""
        self._model()

    def save(self, path: str | os.PathLike) -> None:
        """Write the fitted policy (validated first) to ``path``; see :meth:`Policy.save`."""
        self._model()
        super().save(path)

    def _model(self) -> _Model:
        """The validated model the fitted attributes and hyper-parameters describe.

        Fitted attributes are the model's state: whatever was assigned to
        ``weights_``, ``base_``, ... (or changed in place) is what runs. The
        derived quantities (square roots of ``base_``, frame weights, basis)
        are cached with a copy of what they were derived from and rebuilt, after
        validation, whenever it differs.
        """
        self._check_fitted()
        gains = self._gains()
        cached: _Model | None = self.__dict__.get("_cache")
        if cached is not None and cached.describes(self, gains):
            return cached
        model = self._build_model(gains)
        self._cache = model
        return model

    def _build_model(
        self,
        gains: tuple[int, float, float, float, float, float],
        derived: tuple[NDArray[np.float64], ...] | None = None,
    ) -> _Model:
        """Validate the fitted attributes and derive frame, basis and frame weights.

        ``fit`` passes ``derived = (root, inv_root, coords, centers, widths)``,
        which it has already computed from validated demonstrations: its
        attributes are then only copied, not checked again.
        """
        n_basis, _, _, alpha_x, _, _ = gains
        if derived is None:
            weights, base, start, goal, t, tau = self._checked_attributes(n_basis)
            root, inv_root = sqrt_invsqrt(base, "base_")
            coords = None if self.whiten else congruence_matrix(root)
            centers, widths = _basis(n_basis, alpha_x)
        else:
            root, inv_root, coords, centers, widths = derived
            weights, base, start, goal, t = (
                np.array(getattr(self, name)) for name in _STATE[:-1]
            )
            tau = self.tau_
        if self.whiten:
            frame_weights = weights
        else:
            frame_weights = np.linalg.solve(coords, weights.T).T
        return _Model(
            gains=gains,
            whiten=bool(self.whiten),
            source=(weights, base, start, goal, t, tau),
            m=base.shape[-1],
            root=root,
            inv_root=inv_root,
            centers=centers,
            widths=widths,
            frame_weights=frame_weights,
        )

    def _checked_attributes(self, n_basis: int) -> tuple[Any, ...]:
        """Copies of the fitted attributes (``_STATE``), validated."""
        base = check_spd(real_array(self.base_, "base_"), "base_")
        if base.ndim != 2:
            raise ValueError(
                f"base_ must have shape (m, m); found {base.shape} (assign one SPD matrix)"
            )
        m = base.shape[-1]
        n = m * (m + 1) // 2
        weights = real_array(self.weights_, "weights_")
        if weights.shape != (n_basis, n):
            raise ValueError(
                f"weights_ must have shape (n_basis, n) = ({n_basis}, {n}) for n_basis="
                f"{n_basis} and {m}x{m} matrices; found shape {weights.shape} (assign an "
                "array of that shape, or change n_basis and fit again)"
            )
        ends = {}
        for name in ("start_", "goal_"):
            value = check_spd(real_array(getattr(self, name), name), name)
            if value.shape != (m, m):
                raise ValueError(
                    f"{name} must have shape ({m}, {m}), the shape of base_; found {value.shape}"
                )
            ends[name] = value
        t = check_times(real_array(self.t_, "t_"), "t_")
        tau = positive_float(self.tau_, "tau_")
        return weights, base, ends["start_"], ends["goal_"], t, tau

    # ------------------------------------------------------------------ helpers

    @staticmethod
    def _forcing(phases: NDArray[np.float64], model: _Model) -> NDArray[np.float64]:
        features = nx.forcing_features(phases, model.centers, model.widths)
        return nx.blocked_matmul(features, model.frame_weights)

    # ------------------------------------------------------------------ reproduction

    def reproduce(
        self,
        t: ArrayLike | None = None,
        *,
        goal: ArrayLike | None = None,
        goal_switch: tuple[float, ArrayLike] | None = None,
        start: ArrayLike | None = None,
        tau: float | None = None,
        kernel: str | None = None,
    ) -> NDArray[np.float64]:
        """Integrate the SPD-DMP over a time grid.

        Parameters
        ----------
        t : array_like, shape (T,), optional
            Strictly increasing times; the movement starts at ``t[0]``.
            Default: the first demonstration's grid, stretched by
            ``tau / tau_``.
        goal : array_like, shape (m, m) or (B, m, m), optional
            Goal from the start (``goal_`` by default). A batch of goals gives
            a batch of profiles, integrated together.
        goal_switch : (float, array_like), optional
            ``(t_switch, new_goal)``: from the first grid time
            ``>= t_switch`` the goal moves to ``new_goal`` ((m, m) or
            (B, m, m)) through the goal filter
            :math:`g \\leftarrow \\mathrm{Exp}_g(\\alpha_g \\delta t / \\tau\\,
            \\mathrm{Log}_g(g_{new}))` (docs/conventions.md, "Goal filter").
        start : array_like, shape (m, m) or (B, m, m), optional
            Start (``start_`` by default), at rest.
        tau : float, optional
            Time constant; ``tau_`` (the demonstration's duration) by default.
            ``k * tau_`` runs the same path ``k`` times slower.
        kernel : {"auto", "python", "c"}, optional
            The integration loop of 2x2 matrices: compiled where it builds
            (``"auto"``, the default, else the environment variable
            ``SPD_DMP_KERNEL``), the Python and numpy reference (``"python"``),
            or compiled or an error (``"c"``); the same operations in the same
            order (:mod:`methods.dmp.compiled_rollout`).

        Returns
        -------
        ndarray, shape (T, m, m) or (B, T, m, m)
            SPD matrices; a leading batch axis when ``goal``, ``start`` or the
            new goal is a batch.
        """
        md = self._model()
        kernel = compiled_rollout.resolve_kernel(kernel)
        run = rollout_arguments(
            t, goal, goal_switch, start, tau,
            fitted=(md.t, md.tau, md.goal, md.start), m=md.m, gains=md.gains[1:3],
        )
        grid, s, tau_run, goal_x, start_x, switch, batch = run
        alpha_z, beta_z, alpha_x, alpha_g = md.gains[1:5]
        phases = nx.phase(grid[:-1], tau=tau_run, alpha_x=alpha_x, t0=grid[0])
        forcing = md.forcing_at(phases)
        g = md.in_frame(goal_x)
        goals = np.broadcast_to(g, (1,) + batch + g.shape[-2:])
        if switch is not None and s.size:
            k = int(np.searchsorted(grid[:-1], switch[0], side="left"))
            if k < s.size:
                new = nx.to_frame(switch[1], md.inv_root)
                g, new = np.broadcast_arrays(g, new)
                factors = geodesic_factors(g, new, "goal")
                u = nx.goal_filter_fractions(alpha_g * s[k:-1])
                goals = np.empty((s.size,) + batch + g.shape[-2:])
                goals[: k + 1] = g
                goals[k + 1 :] = geodesic_at(factors, u.reshape((-1,) + (1,) * len(batch)))
        y0 = md.in_frame(start_x)
        try:
            x, _ = nx.rollout(y0, goals, forcing, s, alpha_z, beta_z, root=md.root,
                              kernel=kernel)
        except ZeroDivisionError:  # a state that degenerated in the 2x2 closed form
            raise nx._diverged() from None
        return nx.spd_or_diverged(x)

    # ------------------------------------------------------------------ online

    def reset(
        self,
        *,
        dt: float,
        goal: ArrayLike | None = None,
        start: ArrayLike | None = None,
        tau: float | None = None,
        kernel: str | None = None,
    ) -> None:
        """Start an online rollout with control period ``dt``.

        The successive :meth:`act` calls return the profile that
        ``reproduce(dt * np.arange(T), goal=goal, start=start, tau=tau)``
        returns, to floating-point accuracy.

        Parameters
        ----------
        dt : float
            Control period in seconds.
        goal, start : array_like, shape (m, m), optional
            As in :meth:`reproduce` (no batch).
        tau : float, optional
            As in :meth:`reproduce`.
        kernel : {"auto", "python", "c"}, optional
            As in :meth:`reproduce`, chosen here for the whole rollout.
        """
        md = self._model()
        dt, tau_run, goal_x, start_x = online_arguments(
            dt, goal, start, tau, fitted=(md.tau, md.goal, md.start), m=md.m, gains=md.gains[1:3],
        )
        n = md.m * (md.m + 1) // 2
        kernel = compiled_rollout.resolve_kernel(kernel)
        if md.m == 2:
            kernel = "python" if compiled_rollout.library(kernel) is None else "c"
        self._online = {
            "kernel": kernel,
            "model": md,
            "dt": dt,
            "tau": tau_run,
            "k": 0,
            "y": nx.to_frame(start_x, md.inv_root),
            "z": np.zeros(n),
            "g": nx.to_frame(goal_x, md.inv_root),
            "factors": None,
            "remaining": 1.0,
        }

    def _state(self, what: str) -> dict[str, Any]:
        model = self._model()
        state = getattr(self, "_online", None)
        if state is None:
            raise RuntimeError(f"call reset(dt=...) before {what}")
        if state["model"] is not model:
            raise RuntimeError(
                f"the fitted attributes or hyper-parameters changed since reset(); call "
                f"reset(dt=...) again before {what} so that the rollout runs them"
            )
        return state

    def act(self, observation: ArrayLike | None = None) -> NDArray[np.float64]:
        """Return the SPD matrix of the current control period and step on.

        Parameters
        ----------
        observation : optional
            Ignored: the DMP is a feedforward policy. To feed a measured or
            perturbed matrix back, call :meth:`set_state`.

        Returns
        -------
        ndarray, shape (m, m)
        """
        state = self._state("act")
        md = state["model"]
        alpha_z, beta_z, alpha_x, alpha_g = md.gains[1:5]
        s = state["dt"] / state["tau"]
        t_now = state["k"] * state["dt"]
        phases = nx.phase(np.array([t_now]), tau=state["tau"], alpha_x=alpha_x)
        forcing = self._forcing(phases, md)
        y = state["y"]
        out = nx.spd_or_diverged(nx.from_frame(y, md.root))
        try:
            state["y"], state["z"] = nx.single_step(
                y, state["z"], state["g"], forcing[0], s, alpha_z, beta_z,
                kernel=state["kernel"],
            )
        except ZeroDivisionError:  # a state that degenerated in the 2x2 closed form
            raise nx._diverged() from None
        if state["factors"] is not None:
            state["remaining"] *= 1.0 - alpha_g * s
            state["g"] = geodesic_at(state["factors"], 1.0 - state["remaining"])
        state["k"] += 1
        return out

    def set_goal(self, goal: ArrayLike) -> None:
        """Switch the goal of the online rollout; the goal filter takes it there.

        Parameters
        ----------
        goal : array_like, shape (m, m)
            New goal; from the next :meth:`act` on, the filter moves the
            current goal towards it, as ``reproduce(goal_switch=...)`` does.
        """
        state = self._state("set_goal")
        md = state["model"]
        new = nx.to_frame(check_matrix(goal, "goal", md.m, batch=False), md.inv_root)
        state["factors"] = geodesic_factors(state["g"], new, "goal")
        state["remaining"] = 1.0

    def set_state(self, X: ArrayLike) -> None:
        """Replace the current matrix of the online rollout (a perturbation).

        The scaled velocity and the phase are kept, so the transformation
        system pulls the profile back to the learned behaviour.

        Parameters
        ----------
        X : array_like, shape (m, m)
            SPD matrix.
        """
        state = self._state("set_state")
        md = state["model"]
        state["y"] = nx.to_frame(check_matrix(X, "X", md.m, batch=False), md.inv_root)


_STATE = ("weights_", "base_", "start_", "goal_", "t_", "tau_")

#: Largest memory, in bytes, that :meth:`SPDDMP.fit` may allocate for its regression.
FIT_MEMORY_LIMIT = 4 * 2**30


def _check_fit_memory(n_basis: int, rows: int) -> None:
    """Refuse an ``n_basis`` whose regression would need more than :data:`FIT_MEMORY_LIMIT`.

    The ridge regression holds the design matrix (``rows x n_basis``), its Gram
    matrix and LAPACK's copy of it (``n_basis x n_basis`` each), in float64:
    :math:`8 (2 N^2 + K N)` bytes.
    """
    need = 8 * (2 * n_basis**2 + rows * n_basis)
    if need <= FIT_MEMORY_LIMIT:
        return
    fits = int((math.sqrt(rows**2 + FIT_MEMORY_LIMIT) - rows) / 4)
    raise ValueError(
        f"n_basis = {n_basis} would need {need / 2**30:.1f} GiB for the forcing-term "
        f"regression (two n_basis x n_basis matrices and the {rows} x n_basis design "
        f"matrix), more than the {FIT_MEMORY_LIMIT / 2**30:g} GiB limit "
        f"(methods.dmp.FIT_MEMORY_LIMIT); use n_basis <= {fits} (the default is 50; more "
        f"basis functions than the {rows} forcing-term targets rarely help)"
    )


@functools.lru_cache(maxsize=16)
def _basis(n_basis: int, alpha_x: float) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """:func:`~methods.dmp.numerics.rbf_basis`, refusing an ``alpha_x`` it cannot represent.

    Cached (every fit and every rebuilt model asks for it), as read-only arrays.
    """
    with np.errstate(over="ignore", divide="ignore", under="ignore"):
        centers, widths = nx.rbf_basis(n_basis, alpha_x)
    if not (np.all(centers > 0) and np.all(np.isfinite(widths)) and np.all(np.diff(centers))):
        raise ValueError(
            f"alpha_x = {alpha_x:g} is too large for n_basis = {n_basis}: the phase "
            f"exp(-alpha_x t / tau) falls below the float64 range, so the centres of the "
            "basis functions collapse and their widths overflow; use a smaller alpha_x "
            "(the default is 4, a phase of 0.018 at the end of the movement)"
        )
    centers.flags.writeable = widths.flags.writeable = False
    return centers, widths


def _same(copy: Any, value: Any) -> bool:
    """Whether the user's ``value`` still equals the validated ``copy`` (NaN never does)."""
    if type(value) is np.ndarray and value.dtype == copy.dtype and value.shape == copy.shape:
        return value.tobytes() == copy.tobytes()  # ten times faster than array_equal
    if type(value) is float:
        return value == copy
    try:
        return bool(np.array_equal(copy, value))
    except (TypeError, ValueError):
        return False


@dataclass(frozen=True, eq=False)
class _Model:
    """A validated SPD-DMP: copies of its fitted attributes and what derives from them."""

    gains: tuple[int, float, float, float, float, float]
    whiten: bool
    source: tuple[Any, ...]
    m: int
    root: NDArray[np.float64]
    inv_root: NDArray[np.float64]
    centers: NDArray[np.float64]
    widths: NDArray[np.float64]
    frame_weights: NDArray[np.float64]
    #: The phases of the last reproduction and their forcing terms (see forcing_at).
    memo: dict[str, Any] = field(default_factory=dict)

    def forcing_at(self, phases: NDArray[np.float64]) -> NDArray[np.float64]:
        """The forcing terms at ``phases`` (read-only), reused while the phases repeat.

        Reproductions on one grid (many goals or starts, one after the other)
        share the same phases: their features, a quarter of a reproduction's
        time, are computed once. The model is immutable, so the terms stay valid.
        """
        key = phases.tobytes()
        last = self.memo.get("forcing")
        if last is not None and last[0] == key:
            return last[1]
        forcing = SPDDMP._forcing(phases, self)
        forcing.flags.writeable = False
        self.memo["forcing"] = (key, forcing)
        return forcing

    def in_frame(self, x: NDArray[np.float64]) -> NDArray[np.float64]:
        """``to_frame(x)``, computed once (read-only) for the model's own start and goal."""
        for name, own in (("start", self.start), ("goal", self.goal)):
            if x is own:
                frame = self.memo.get(name)
                if frame is None:
                    frame = nx.to_frame(own, self.inv_root)
                    frame.flags.writeable = False
                    self.memo[name] = frame
                return frame
        return nx.to_frame(x, self.inv_root)

    @property
    def start(self) -> NDArray[np.float64]:
        return self.source[2]

    @property
    def goal(self) -> NDArray[np.float64]:
        return self.source[3]

    @property
    def t(self) -> NDArray[np.float64]:
        return self.source[4]

    @property
    def tau(self) -> float:
        return self.source[5]

    def describes(self, policy: SPDDMP, gains: tuple[Any, ...]) -> bool:
        """Whether ``policy``'s hyper-parameters and fitted attributes are still these."""
        if gains != self.gains or bool(policy.whiten) != self.whiten:
            return False
        return all(_same(copy, getattr(policy, name)) for name, copy in zip(_STATE, self.source))


register("spd-dmp", SPDDMP, label="SPD-DMP")
