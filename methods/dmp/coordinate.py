"""A DMP in Euclidean coordinates ``y = phi(X)`` of an SPD matrix: the shared base.

The baselines the geometry-aware DMP is compared with map each matrix to a
vector of coordinates, run one classical DMP per coordinate, and map the
result back with :math:`X = \\phi^{-1}(y)`:

.. math::

    \\tau \\dot z &= \\alpha_z\\big(\\beta_z (g - y) - z\\big) + \\mathcal{F}(x), \\qquad
    \\tau \\dot y = z, \\\\
    \\tau \\dot x &= -\\alpha_x x, \\qquad \\tau \\dot g = \\alpha_g (g_{new} - g),

with :math:`g = \\phi(X_g)` and :math:`\\mathcal{F}(x) = \\sum_i w_i \\Psi_i(x)
/ \\sum_i \\Psi_i(x)\\, x`. Everything except :math:`\\phi` is
:class:`methods.SPDDMP`'s: the same defaults for the gains, the same exact
phase, radial basis functions and ridge regression
(:mod:`methods.dmp.numerics`), the same forward-difference targets and
semi-implicit Euler step (the scaled velocity first, the coordinates moved
with the new one), and the same goal filter, whose fraction of the way to
the new goal after each step is
:func:`~methods.dmp.numerics.goal_filter_fractions`; it moves the goal along
the straight line between the coordinates of the old and new goals (the
geodesic of the flat metric that :math:`\\phi` induces). A comparison with
SPD-DMP therefore isolates the representation.

With :math:`s_l = \\delta t_l / \\tau`, the step is linear:

.. math::

    z_{l+1} = (1 - s_l \\alpha_z) z_l - s_l \\alpha_z \\beta_z y_l
        + s_l u_l, \\qquad y_{l+1} = y_l + s_l z_{l+1},
    \\qquad u_l = \\alpha_z \\beta_z g_l + \\mathcal{F}_l,

and fitting inverts it exactly: :math:`z_0 = 0`,
:math:`z_{l+1} = (y_{l+1} - y_l) / s_l` and
:math:`\\mathcal{F}_l = (z_{l+1} - z_l) / s_l - \\alpha_z(\\beta_z (g - y_l) - z_l)`,
so the reproduction error is that of the basis functions only.
"""

from __future__ import annotations

import inspect
import math
from abc import abstractmethod
from collections.abc import Sequence
from typing import Any, ClassVar

import numpy as np
from numpy.typing import ArrayLike, NDArray

from methods.base import Policy, as_demonstrations
from methods.dmp import numerics as nx
from methods.dmp.checks import check_matrix, dmp_gains, online_arguments, rollout_arguments
from methods.dmp.spd_dmp import SPDDMP
from spd_envs import Demonstration
from spd_envs._validation import positive_float
from spd_envs.demonstration import check_times
from spd_envs.manifold import check_spd

__all__ = ["CoordinateDMP", "SPD_DMP_DEFAULTS"]

#: SPDDMP's default hyper-parameters, which every coordinate DMP shares.
SPD_DMP_DEFAULTS: dict[str, Any] = {
    name: p.default
    for name, p in inspect.signature(SPDDMP.__init__).parameters.items()
    if p.default is not inspect.Parameter.empty
}


def step_matrices(
    s: NDArray[np.float64], alpha_z: float, beta_z: float
) -> NDArray[np.float64]:
    """Matrices :math:`A_l` of the linear step :math:`(y, z) \\leftarrow A_l (y, z) + b_l u_l`.

    .. math:: A_l = \\begin{pmatrix} 1 - s_l^2 \\alpha_z \\beta_z & s_l (1 - s_l \\alpha_z) \\\\
              -s_l \\alpha_z \\beta_z & 1 - s_l \\alpha_z \\end{pmatrix},\\qquad
              b_l = (s_l^2, s_l)^T

    Parameters
    ----------
    s : ndarray, shape (K,)
        :math:`\\delta t_l / \\tau`.
    alpha_z, beta_z : float

    Returns
    -------
    ndarray, shape (K, 2, 2)
    """
    azbz = alpha_z * beta_z
    a = np.empty(s.shape + (2, 2))
    a[:, 0, 0] = 1.0 - s * s * azbz
    a[:, 0, 1] = s * (1.0 - s * alpha_z)
    a[:, 1, 0] = -s * azbz
    a[:, 1, 1] = 1.0 - s * alpha_z
    return a


def linear_rollout(
    y0: NDArray[np.float64],
    goals: NDArray[np.float64],
    forcing: NDArray[np.float64],
    s: NDArray[np.float64],
    alpha_z: float,
    beta_z: float,
) -> NDArray[np.float64]:
    """Integrate the coordinate DMP from rest over a grid (see the module docstring).

    Parameters
    ----------
    y0 : ndarray, shape (..., n)
        Start coordinates.
    goals : ndarray, shape (K or 1, ..., n)
        Goal coordinates of each of the ``K`` steps (batch axes broadcast).
    forcing : ndarray, shape (K, n)
    s : ndarray, shape (K,)
    alpha_z, beta_z : float

    Returns
    -------
    ndarray, shape (..., K + 1, n)
        Coordinates at every grid point, ``y0`` first.
    """
    k = s.shape[0]
    n = y0.shape[-1]
    batch = np.broadcast_shapes(y0.shape[:-1], goals.shape[1:-1])
    u = alpha_z * beta_z * np.broadcast_to(goals, (goals.shape[0],) + batch + (n,))
    u = u + forcing.reshape((k,) + (1,) * len(batch) + (n,))
    # reshape(k, -1) cannot infer the width of a one-sample grid (k = 0)
    u = np.broadcast_to(u, (k,) + batch + (n,)).reshape(k, math.prod(batch) * n)
    # all coordinates of all rollouts share A_l: one (2, 2) @ (2, N) product per step
    b = np.stack([s * s, s], axis=-1)
    c = b[:, :, None] * u[:, None, :]
    a = step_matrices(s, alpha_z, beta_z)
    out = np.empty((k + 1, u.shape[1]))
    state = np.zeros((2, u.shape[1]))
    state[0] = np.broadcast_to(y0, batch + (n,)).reshape(-1)
    out[0] = state[0]
    for j in range(k):
        state = a[j] @ state
        state += c[j]
        out[j + 1] = state[0]
    return np.moveaxis(out.reshape((k + 1,) + batch + (n,)), 0, -2)


class CoordinateDMP(Policy):
    """A DMP on Euclidean coordinates :math:`y = \\phi(X)` of SPD matrices.

    Subclasses define the coordinates (:meth:`_encode`) and their inverse
    (:meth:`_decode`); the rest is shared and is :class:`methods.SPDDMP`'s
    up to the representation (see the module docstring).

    Parameters
    ----------
    n_basis : int
        Number N of radial basis functions of the forcing term.
    alpha_z : float
        Gain of the transformation system (time constant
        :math:`2 \\tau / \\alpha_z` of the critically damped attractor). The
        Euler step is stable for :math:`\\delta t / \\tau \\le 1.657 / \\alpha_z`
        (:func:`~methods.dmp.numerics.max_stable_step`, exact for this
        linear system).
    beta_z : float, optional
        Second gain; ``alpha_z / 4`` (critical damping) when None.
    alpha_x : float
        Decay rate of the phase :math:`x = \\exp(-\\alpha_x t / \\tau)`.
    alpha_g : float
        Gain of the goal filter, time constant :math:`\\tau / \\alpha_g`.
    regularization : float
        Ridge coefficient :math:`\\lambda \\ge 0` of the weight regression.

    The defaults are :class:`methods.SPDDMP`'s.

    Attributes
    ----------
    weights_ : ndarray, shape (n_basis, n)
        Forcing-term weights, one column per coordinate.
    start_, goal_ : ndarray, shape (m, m)
        Default start and goal: the first and last samples (over several
        demonstrations, the matrices of the mean coordinates).
    t_ : ndarray, shape (T,)
        Times of the first demonstration, the default time grid.
    tau_ : float
        Duration of the first demonstration, the default :math:`\\tau`.
    """

    supports_goal_switching: ClassVar[bool] = True
    _fitted_attributes: ClassVar[tuple[str, ...]] = ("weights_", "start_", "goal_", "t_", "tau_")

    def __init__(
        self,
        n_basis: int = SPD_DMP_DEFAULTS["n_basis"],
        *,
        alpha_z: float = SPD_DMP_DEFAULTS["alpha_z"],
        beta_z: float | None = SPD_DMP_DEFAULTS["beta_z"],
        alpha_x: float = SPD_DMP_DEFAULTS["alpha_x"],
        alpha_g: float = SPD_DMP_DEFAULTS["alpha_g"],
        regularization: float = SPD_DMP_DEFAULTS["regularization"],
    ) -> None:
        self.n_basis = n_basis
        self.alpha_z = alpha_z
        self.beta_z = beta_z
        self.alpha_x = alpha_x
        self.alpha_g = alpha_g
        self.regularization = regularization

    # ------------------------------------------------------------------ coordinates

    @staticmethod
    @abstractmethod
    def _encode(x: NDArray[np.float64]) -> NDArray[np.float64]:
        """Coordinates :math:`\\phi(X)`, shape ``(..., n)``, of SPD matrices ``(..., m, m)``."""

    @staticmethod
    @abstractmethod
    def _decode(y: NDArray[np.float64], m: int) -> NDArray[np.float64]:
        """Symmetric matrices :math:`\\phi^{-1}(y)`, shape ``(..., m, m)``."""

    # ------------------------------------------------------------------ parameters

    def _gains(self) -> tuple[int, float, float, float, float, float]:
        """Validated ``(n_basis, alpha_z, beta_z, alpha_x, alpha_g, regularization)``."""
        return dmp_gains(self)

    # ------------------------------------------------------------------ learning

    def fit(self, demos: Demonstration | Sequence[Demonstration]) -> CoordinateDMP:
        """Learn the forcing term of every coordinate from one demonstration or several.

        Several demonstrations are regressed jointly, each with its own
        duration as :math:`\\tau` and its own last sample as goal; the default
        start and goal are the matrices of the mean coordinates of the first
        and last samples.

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
            On invalid hyper-parameters, fewer than 3 samples or mixed matrix
            sizes. Nothing is fitted when it raises.
        """
        n_basis, alpha_z, beta_z, alpha_x, _, reg = self._gains()
        items = as_demonstrations(demos, min_samples=3)
        centers, widths = nx.rbf_basis(n_basis, alpha_x)
        features, targets, firsts, lasts = [], [], [], []
        for demo in items:
            t = demo.t
            y = self._encode(demo.X)
            tau = t[-1] - t[0]
            s = (np.diff(t) / tau)[:, None]
            z = np.zeros_like(y)
            z[1:] = np.diff(y, axis=0) / s
            targets.append((z[1:] - z[:-1]) / s - alpha_z * (beta_z * (y[-1] - y[:-1]) - z[:-1]))
            phases = nx.phase(t[:-1], tau=tau, alpha_x=alpha_x, t0=t[0])
            features.append(nx.forcing_features(phases, centers, widths))
            firsts.append(y[0])
            lasts.append(y[-1])
        weights = nx.ridge_weights(np.concatenate(features), np.concatenate(targets), reg)
        if not np.all(np.isfinite(weights)):
            raise ValueError(
                "the forcing-term regression gave non-finite weights; increase "
                "regularization or reduce n_basis"
            )
        m = items[0].dim
        self.weights_ = weights
        self.start_ = self._decode(np.mean(firsts, axis=0), m)
        self.goal_ = self._decode(np.mean(lasts, axis=0), m)
        self.t_ = items[0].t.copy()
        self.tau_ = float(items[0].t[-1] - items[0].t[0])
        self._derive()
        return self

    def _restore(self) -> None:
        """Validate the attributes read by :meth:`load`, then derive the rest."""
        n_basis = self._gains()[0]
        start = check_spd(self.start_, "start_")
        if start.ndim != 2:
            raise ValueError(f"start_ must have shape (m, m); found {start.shape}")
        m = start.shape[-1]
        n = m * (m + 1) // 2
        weights = np.asarray(self.weights_, dtype=np.float64)
        if weights.shape != (n_basis, n) or not np.all(np.isfinite(weights)):
            raise ValueError(
                f"weights_ must be a finite array of shape (n_basis, n) = ({n_basis}, {n}); "
                f"found shape {weights.shape}"
            )
        if check_spd(self.goal_, "goal_").shape != (m, m):
            raise ValueError(f"goal_ must have shape ({m}, {m})")
        check_times(self.t_, "t_")
        positive_float(self.tau_, "tau_")
        self._derive()

    def _derive(self) -> None:
        n_basis, alpha_z, beta_z, alpha_x, alpha_g, _ = self._gains()
        self._m = int(np.shape(self.start_)[-1])
        self._gain = (alpha_z, beta_z, alpha_x, alpha_g)
        self._centers, self._widths = nx.rbf_basis(n_basis, alpha_x)
        self._online: dict[str, Any] | None = None

    # ------------------------------------------------------------------ helpers

    def _forcing(self, phases: NDArray[np.float64]) -> NDArray[np.float64]:
        return nx.forcing_features(phases, self._centers, self._widths) @ self.weights_

    # ------------------------------------------------------------------ reproduction

    def reproduce(
        self,
        t: ArrayLike | None = None,
        *,
        goal: ArrayLike | None = None,
        goal_switch: tuple[float, ArrayLike] | None = None,
        start: ArrayLike | None = None,
        tau: float | None = None,
    ) -> NDArray[np.float64]:
        """Integrate the coordinate DMP over a time grid and map back to matrices.

        Parameters
        ----------
        t : array_like, shape (T,), optional
            Strictly increasing times; the movement starts at ``t[0]``.
            Default: the first demonstration's grid, stretched by
            ``tau / tau_``.
        goal : array_like, shape (m, m) or (B, m, m), optional
            SPD goal (``goal_`` by default); a batch gives a batch of profiles.
        goal_switch : (float, array_like), optional
            ``(t_switch, new_goal)``: from the first grid time ``>= t_switch``
            the goal coordinates move to those of ``new_goal`` through the goal
            filter :math:`g \\leftarrow g + \\alpha_g \\delta t / \\tau\\,
            (g_{new} - g)`.
        start : array_like, shape (m, m) or (B, m, m), optional
            SPD start (``start_`` by default), at rest.
        tau : float, optional
            Time constant; ``tau_`` by default.

        Returns
        -------
        ndarray, shape (T, m, m) or (B, T, m, m)
            Symmetric matrices :math:`\\phi^{-1}(y(t))`, as computed: whether
            they are positive definite depends on the coordinates.
        """
        self._check_fitted()
        run = rollout_arguments(
            t, goal, goal_switch, start, tau,
            fitted=(self.t_, self.tau_, self.goal_, self.start_), m=self._m,
            gains=self._gain[:2],
        )
        grid, s, tau_run, goal_x, start_x, switch, batch = run
        alpha_z, beta_z, alpha_x, alpha_g = self._gain
        forcing = self._forcing(nx.phase(grid[:-1], tau=tau_run, alpha_x=alpha_x, t0=grid[0]))
        g = self._encode(goal_x)
        goals = np.broadcast_to(g, (1,) + batch + g.shape[-1:])
        if switch is not None and s.size:
            k = int(np.searchsorted(grid[:-1], switch[0], side="left"))
            if k < s.size:
                g, new = np.broadcast_arrays(g, self._encode(switch[1]))
                u = nx.goal_filter_fractions(alpha_g * s[k:-1])
                u = u.reshape((-1,) + (1,) * g.ndim)
                goals = np.empty((s.size,) + batch + g.shape[-1:])
                goals[: k + 1] = g
                goals[k + 1 :] = g + u * (new - g)
        y = linear_rollout(self._encode(start_x), goals, forcing, s, alpha_z, beta_z)
        with np.errstate(over="ignore", invalid="ignore"):  # reported below
            out = self._decode(y, self._m)
        if self.spd_output:
            return nx.spd_or_diverged(out)
        if not np.all(np.isfinite(out)):
            raise ValueError(
                "the DMP integration overflowed (the profile is no longer finite); use a "
                "smaller time step dt / tau or smaller gains"
            )
        return out

    # ------------------------------------------------------------------ online

    def reset(
        self,
        *,
        dt: float,
        goal: ArrayLike | None = None,
        start: ArrayLike | None = None,
        tau: float | None = None,
    ) -> None:
        """Start an online rollout with control period ``dt``.

        The successive :meth:`act` calls return the profile of
        ``reproduce(dt * np.arange(T), goal=goal, start=start, tau=tau)``,
        to floating-point accuracy.

        Parameters
        ----------
        dt : float
            Control period in seconds.
        goal, start : array_like, shape (m, m), optional
            As in :meth:`reproduce` (no batch).
        tau : float, optional
            As in :meth:`reproduce`.
        """
        self._check_fitted()
        dt, tau_run, goal_x, start_x = online_arguments(
            dt, goal, start, tau, fitted=(self.tau_, self.goal_, self.start_), m=self._m,
            gains=self._gain[:2],
        )
        alpha_z, beta_z = self._gain[:2]
        s = dt / tau_run
        y0 = self._encode(start_x)
        self._online = {
            "dt": dt,
            "tau": tau_run,
            "s": s,
            "a": step_matrices(np.array([s]), alpha_z, beta_z)[0],
            "b": np.array([[s * s], [s]]),
            "k": 0,
            "state": np.stack([y0, np.zeros_like(y0)]),
            "g": self._encode(goal_x),
            "from": None,
            "to": None,
            "remaining": 1.0,
        }

    def _state(self, what: str) -> dict[str, Any]:
        self._check_fitted()
        if getattr(self, "_online", None) is None:
            raise RuntimeError(f"call reset(dt=...) before {what}")
        return self._online  # type: ignore[return-value]

    def _step_online(self) -> NDArray[np.float64]:
        """The current matrix as computed; advance the state by one control period."""
        state = self._state("act")
        alpha_z, beta_z, alpha_x, alpha_g = self._gain
        t_now = state["k"] * state["dt"]
        forcing = self._forcing(nx.phase(np.array([t_now]), tau=state["tau"], alpha_x=alpha_x))
        current = state["state"]
        out = self._decode(current[0], self._m)
        if self.spd_output:
            nx.spd_or_diverged(out)
        u = alpha_z * beta_z * state["g"] + forcing[0]
        nxt = state["a"] @ current
        nxt += state["b"] * u
        state["state"] = nxt
        if state["to"] is not None:
            state["remaining"] *= 1.0 - alpha_g * state["s"]
            state["g"] = state["from"] + (1.0 - state["remaining"]) * (state["to"] - state["from"])
        state["k"] += 1
        return out

    def act(self, observation: ArrayLike | None = None) -> NDArray[np.float64]:
        """Return the matrix of the current control period and step on.

        Parameters
        ----------
        observation : optional
            Ignored: the DMP is a feedforward policy.

        Returns
        -------
        ndarray, shape (m, m)
        """
        return self._step_online()

    def set_goal(self, goal: ArrayLike) -> None:
        """Switch the goal of the online rollout; the goal filter takes it there.

        Parameters
        ----------
        goal : array_like, shape (m, m)
            New SPD goal; from the next :meth:`act` on, the goal coordinates
            move towards its coordinates, as ``reproduce(goal_switch=...)`` does.
        """
        state = self._state("set_goal")
        state["to"] = self._encode(check_matrix(goal, "goal", self._m, batch=False))
        state["from"] = state["g"].copy()
        state["remaining"] = 1.0
