"""Stable dynamical systems on the SPD manifold (SDS-RM) as a Policy.

Saveriano, Abu-Dakka & Kyrki, "Learning stable robotic skills on Riemannian
manifolds", Robotics and Autonomous Systems 169, 2023. In the tangent space
at the goal :math:`G`, in whitened Mandel coordinates
:math:`y = vec(\\mathrm{logm}(G^{-1/2} X G^{-1/2}))`, a globally stable base
system :math:`\\dot s = -k s` is mapped onto the demonstrations by a
diffeomorphism :math:`\\phi` learned with a GMM/GMR from pairs (base-system
sample, demonstration sample) taken at the same time. The learned system is

.. math::

    \\dot y = J_\\phi(s)\\, (-k s), \\quad s = \\phi^{-1}(y), \\qquad
    X = G^{1/2} \\mathrm{expm}(mat(y)) G^{1/2} = \\mathrm{Exp}_G(G^{1/2} mat(y) G^{1/2}),

whose flow is :math:`y(t) = \\phi(e^{-k t} s_0)`: it reaches :math:`\\phi(0) = 0`,
the goal, from every start. The numerics are in :mod:`methods.sds_rm.numerics`.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any, ClassVar

import numpy as np
from numpy.typing import ArrayLike, NDArray
from threadpoolctl import threadpool_limits

from methods.base import Policy, as_demonstrations
from methods.dmp.checks import check_matrix, parse_switch
from methods.registry import register
from methods.sds_rm import numerics as nx
from spd_envs import Demonstration
from spd_envs._validation import boolean, positive_float, positive_int
from spd_envs.demonstration import check_times
from spd_envs.geometry.kernels import (
    sqrt_invsqrt,
    whitened_exp,
    whitened_log,
)
from spd_envs.manifold import check_spd, frechet_mean

__all__ = ["SDSRM"]

#: :math:`k T` when ``gain`` is None: the base system keeps :math:`e^{-1.82}
#: \\approx 16\\,\\%` of its start at the end of the demonstration, the authors'
#: R-LASA setting (0.606 /s for its 3 s demonstrations).
_DEFAULT_DECAY = 1.82
_START_STATES = ("identity", "inverse")


class SDSRM(Policy):
    """Stable SPD skill: a GMR diffeomorphism of a linear system at the goal.

    Fitting: each demonstration, subsampled every ``subsample`` samples (the
    last ``dense_end`` fraction of its samples all kept), is expressed in
    whitened Mandel coordinates :math:`y_i` at the goal and paired with the
    base-system sample :math:`s_i = e^{-k (t_i - t_0)} y_0` started at its
    first sample (plus ``rest_pairs`` pairs at rest at the goal); a GMM with
    ``n_components`` full-covariance Gaussians is fitted by EM (scikit-learn's algorithm,
    :func:`methods.sds_rm.numerics.fit_joint_gmm`) to the pairs
    :math:`(s_i, y_i)`, its last component's mean pinned to the goal pair
    :math:`(0, 0)`. The diffeomorphism is the GMR mean shifted to fix the
    origin exactly, :math:`\\phi(x) = \\mathrm{GMR}(x) - \\mathrm{GMR}(0)`
    (the pinned component makes the shift tiny).

    Reproduction from a start :math:`X_0`: a base state :math:`s_0`
    (``start_state``: :math:`y_0` itself, or :math:`\\phi^{-1}(y_0)` by
    Newton's method with the analytic Jacobian) and
    :math:`y(t) = \\phi(e^{-k t} s_0) + e^{-c k t} r_0` with
    :math:`r_0 = y_0 - \\phi(s_0)` and :math:`c` = ``remainder_decay``, so
    the rollout starts exactly at :math:`X_0` and the remainder decays
    :math:`c` times faster than the base system (GMR is not
    guaranteed to be invertible). With :math:`r_0 = 0` this is the
    exact flow of the system of the module docstring, sampled on the grid
    rather than Euler-stepped; every sample is SPD by construction, and the
    state reaches the goal from any start since :math:`s \\to 0`,
    :math:`\\phi(0) = 0`.

    Parameters
    ----------
    n_components : int, default 10
        Gaussians of the joint GMM (the authors' R-LASA setting).
    gain : float, optional
        :math:`k` in 1/s. None: :math:`1.82 / T`, with :math:`T` the mean
        duration of the demonstrations: the base system keeps 16 % of its
        start at the end, as with the authors' R-LASA value 0.606 /s (their
        script computes it as the number :math:`T / 5`). Faster decays
        (:math:`5 / T`) compress the end of every demonstration into a small
        neighbourhood of the origin, which the GMR fits poorly (measured in
        docs/stable-skills.md).
    subsample : int, default 10
        Every ``subsample``-th sample (and the last) of each demonstration is
        a training pair, as in the authors' evaluation.
    reg_covar : float, default 1e-5
        Added to the covariance diagonals (whitened coordinates are unit-free;
        the authors add 1e-5 to data scaled by 1/100, which for R-LASA's
        goal :math:`100 I` are these coordinates).
    max_iter : int, default 500
        Largest number of EM iterations.
    tol : float, default 1e-6
        EM tolerance on the change of the mean log-likelihood.
    random_state : int, optional, default 0
        Seed of the k-means initialization of EM (the only random draw).
    newton_max_iter : int, default 50
        Newton iterations of each inversion :math:`\\phi^{-1}`.
    residual : bool, default False
        Regress the displacement :math:`y - s` instead of :math:`y`
        (:math:`\\phi(x) = x + \\mathrm{GMR}(x) - \\mathrm{GMR}(0)`).
    start_state : {"identity", "inverse"}, default "identity"
        Base state of a start :math:`y_0`: :math:`s_0 = y_0` (the authors'
        rollout: a base trajectory starts where its demonstration starts) or
        :math:`s_0 = \\phi^{-1}(y_0)` by Newton's method. With "identity" the
        remainder :math:`r_0 = y_0 - \\phi(y_0)` decays with the base system.
        "inverse" sends starts near the data's border far out, where GMR
        shrinks towards its components (measured in docs/stable-skills.md).
    rest_pairs : int, default 10
        Pairs appended to each demonstration in which it rests at its last
        sample while the base system goes on decaying from its last value to
        1e-3 of its first (geometric spacing). They say what the map does
        between the base system's end value and the origin, so the pinned
        component and :math:`\\phi(0) = 0` agree with the data (measured in
        docs/stable-skills.md; 0 turns them off).
    dense_end : float, default 0.05
        The last ``dense_end`` fraction of each demonstration's samples are
        all training pairs (50 of R-LASA's 1000). A demonstration's final
        approach (the last few percent of its samples, where it drops to the
        goal) is paired with a base state that barely moves (it keeps 16 % of
        its start), so the map is steepest there; with every 10th sample
        only, the GMR smooths the drop and the rollout ends short of the goal
        (docs/stable-skills.md). 0: every ``subsample``-th sample only, as
        the authors do.
    remainder_decay : float, default 3.0
        :math:`c`: the remainder :math:`r_0` (the start's mismatch with the
        map's image) decays as :math:`e^{-c k t}`. The authors' rollout
        drops it after the first step; 1 lets it decay with the base system
        (16 % of it left at the end of the demonstration).

    Attributes
    ----------
    priors_ : ndarray, shape (K,)
    means_ : ndarray, shape (K, 2 n)
        Base coordinates first, then demonstration coordinates; ``n = m (m + 1) / 2``.
    covariances_ : ndarray, shape (K, 2 n, 2 n)
    goal_, start_ : ndarray, shape (m, m)
        Goal (Fréchet mean of the last samples) and default start (of the
        first samples).
    gain_ : float
        :math:`k` used.
    t_ : ndarray, shape (T,)
        The first demonstration's times, the default grid of :meth:`reproduce`.
    n_iter_ : int
    converged_ : bool
        Of the EM.

    Notes
    -----
    A new goal :math:`G'` (``goal``, ``goal_switch``, :meth:`set_goal`) moves
    the attractor: the learned map is kept in whitened coordinates, so the
    skill is carried by the congruence :math:`X \\mapsto G'^{1/2} G^{-1/2} X
    G^{-1/2} G'^{1/2}` (same shape relative to the goal). On a switch the
    current matrix is kept, re-expressed at :math:`G'`, its base state
    recomputed by :math:`\\phi^{-1}`, and the system converges to
    :math:`G'`. The system is autonomous (``autonomous`` is True): time
    enters only through the elapsed time of the integration, so a
    perturbation (:meth:`set_state`) is recovered from rather than tracked
    back to a time-indexed reference.
    """

    method: ClassVar[str] = "sds-rm"
    supports_goal_switching: ClassVar[bool] = True
    #: State-driven: the rollout depends on the state, not on a phase or clock.
    autonomous: ClassVar[bool] = True
    _fitted_attributes: ClassVar[tuple[str, ...]] = (
        "priors_",
        "means_",
        "covariances_",
        "goal_",
        "start_",
        "gain_",
        "t_",
        "n_iter_",
        "converged_",
    )

    def __init__(
        self,
        n_components: int = 10,
        *,
        gain: float | None = None,
        subsample: int = 10,
        reg_covar: float = 1e-5,
        max_iter: int = 500,
        tol: float = 1e-6,
        random_state: int | None = 0,
        newton_max_iter: int = 50,
        residual: bool = False,
        start_state: str = "identity",
        rest_pairs: int = 10,
        dense_end: float = 0.05,
        remainder_decay: float = 3.0,
    ) -> None:
        self.n_components = n_components
        self.gain = gain
        self.subsample = subsample
        self.reg_covar = reg_covar
        self.max_iter = max_iter
        self.tol = tol
        self.random_state = random_state
        self.newton_max_iter = newton_max_iter
        self.residual = residual
        self.start_state = start_state
        self.rest_pairs = rest_pairs
        self.dense_end = dense_end
        self.remainder_decay = remainder_decay

    # ------------------------------------------------------------------ parameters

    def _check_params(self) -> None:
        positive_int(self.n_components, "n_components")
        if self.gain is not None:
            positive_float(self.gain, "gain")
        positive_int(self.subsample, "subsample")
        positive_float(self.reg_covar, "reg_covar")
        positive_int(self.max_iter, "max_iter")
        positive_float(self.tol, "tol")
        positive_int(self.newton_max_iter, "newton_max_iter")
        if (
            isinstance(self.rest_pairs, bool)
            or not isinstance(self.rest_pairs, (int, np.integer))
            or self.rest_pairs < 0
        ):
            raise ValueError(f"rest_pairs must be an integer >= 0; found {self.rest_pairs!r}")
        if (
            isinstance(self.dense_end, bool)
            or not isinstance(self.dense_end, (int, float, np.integer, np.floating))
            or not 0.0 <= self.dense_end <= 1.0
        ):
            raise ValueError(
                f"dense_end must be a fraction in [0, 1] of a demonstration's samples; "
                f"found {self.dense_end!r}"
            )
        positive_float(self.remainder_decay, "remainder_decay")
        boolean(self.residual, "residual")
        if self.start_state not in _START_STATES:
            raise ValueError(
                f"start_state must be one of {_START_STATES}; found {self.start_state!r}"
            )
        if self.random_state is not None and (
            isinstance(self.random_state, bool)
            or not isinstance(self.random_state, (int, np.integer))
        ):
            raise ValueError(
                f"random_state must be None or an int seed; found {self.random_state!r}"
            )

    # ------------------------------------------------------------------ learning

    def fit(self, demos: Demonstration | Sequence[Demonstration]) -> SDSRM:
        """Learn the diffeomorphism from one demonstration or several.

        Parameters
        ----------
        demos : Demonstration or sequence of Demonstration
            At least 2 samples each, same matrix size, all ending near one
            goal (their last samples' Fréchet mean is taken as the goal).

        Returns
        -------
        self

        Raises
        ------
        ValueError
            On bad hyper-parameters, mixed matrix sizes, or fewer training
            pairs than ``n_components``. Nothing is fitted when it raises.
        """
        self._check_params()
        items = as_demonstrations(demos, min_samples=2)
        if len(items) == 1:
            start, goal = items[0].X[0], items[0].X[-1]
        else:
            start = frechet_mean(np.stack([d.X[0] for d in items]))
            goal = frechet_mean(np.stack([d.X[-1] for d in items]))
        root, inv_root = sqrt_invsqrt(goal, "goal")
        durations = [d.t[-1] - d.t[0] for d in items]
        gain = _DEFAULT_DECAY / float(np.mean(durations)) if self.gain is None else float(self.gain)
        base, target = [], []
        for demo in items:
            idx = self._pair_indices(demo.n_samples)
            y = whitened_log(inv_root, demo.X[idx])
            decay = np.exp(-gain * (demo.t[idx] - demo.t[0]))
            base.append(decay[:, None] * y[0])
            target.append(y)
            if self.rest_pairs:
                # the demonstration rests at its last sample while the base system
                # decays from its last value to 1e-3 of its first
                rest = np.geomspace(decay[-1], 1e-3, self.rest_pairs + 1)[1:]
                base.append(rest[:, None] * y[0])
                target.append(np.repeat(y[-1:], self.rest_pairs, axis=0))
        base_x, target_y = np.concatenate(base), np.concatenate(target)
        data = np.hstack([base_x, target_y - base_x if self.residual else target_y])
        if self.n_components > data.shape[0]:
            raise ValueError(
                f"n_components must be <= the number of training pairs ({data.shape[0]} with "
                f"subsample={self.subsample}); found {self.n_components} (use fewer "
                "components or a smaller subsample)"
            )
        # small matrices: BLAS threads cost more than they give (and oversubscribe
        # when trials run in parallel)
        with threadpool_limits(1):
            priors, means, covs, n_iter, converged = nx.fit_joint_gmm(
                data,
                self.n_components,
                pinned=np.zeros(data.shape[1]),
                reg_covar=self.reg_covar,
                max_iter=self.max_iter,
                tol=self.tol,
                random_state=self.random_state,
            )
        self.priors_ = priors
        self.means_ = means
        self.covariances_ = covs
        self.goal_ = goal
        self.start_ = start
        self.gain_ = gain
        self.t_ = np.array(items[0].t)
        self.n_iter_ = n_iter
        self.converged_ = converged
        self._derive()
        return self

    def _pair_indices(self, n: int) -> NDArray[np.intp]:
        """Samples of an ``n``-sample demonstration that become training pairs."""
        return np.unique(np.r_[np.arange(0, n, self.subsample), n - 1,
                               np.arange(n - int(round(self.dense_end * n)), n)])

    def _restore(self) -> None:
        """Validate the attributes read by :meth:`load`, then derive the rest."""
        self._check_params()
        goal = check_spd(self.goal_, "goal_")
        if goal.ndim != 2:
            raise ValueError(f"goal_ must have shape (m, m); found {goal.shape}")
        m = goal.shape[0]
        n = m * (m + 1) // 2
        if check_spd(self.start_, "start_").shape != (m, m):
            raise ValueError(f"start_ must have shape ({m}, {m})")
        priors = np.asarray(self.priors_, dtype=np.float64)
        k = priors.shape[0] if priors.ndim == 1 else -1
        if k < 1 or not np.all(priors >= 0) or not math.isclose(priors.sum(), 1.0, abs_tol=1e-8):
            raise ValueError(
                f"priors_ must be K >= 1 non-negative weights summing to 1; found {priors}"
            )
        if np.shape(self.means_) != (k, 2 * n) or not np.all(np.isfinite(self.means_)):
            raise ValueError(
                f"means_ must be a finite array of shape ({k}, {2 * n}); found shape "
                f"{np.shape(self.means_)}"
            )
        check_spd(self.covariances_, "covariances_")
        if np.shape(self.covariances_) != (k, 2 * n, 2 * n):
            raise ValueError(
                f"covariances_ must have shape ({k}, {2 * n}, {2 * n}); found "
                f"{np.shape(self.covariances_)}"
            )
        positive_float(self.gain_, "gain_")
        check_times(self.t_, "t_")
        self.n_iter_ = int(self.n_iter_)
        self.converged_ = bool(self.converged_)
        self._derive()

    def _derive(self) -> None:
        """GMR terms, the origin offset and the goal's roots from the fitted attributes."""
        self._m = self.goal_.shape[-1]
        self._forward = nx.ConditionalGMM.from_joint(self.priors_, self.means_, self.covariances_)
        self._reverse = nx.ConditionalGMM.from_joint(
            self.priors_, self.means_, self.covariances_, reverse=True
        )
        n = self.means_.shape[1] // 2
        self._offset = nx.conditional(np.zeros((1, n)), self._forward)[0][0]
        self._roots = sqrt_invsqrt(self.goal_, "goal_")
        self._online: dict[str, Any] | None = None

    # ------------------------------------------------------------------ the map

    def diffeomorphism(
        self, x: ArrayLike, *, jacobian: bool = False
    ) -> NDArray[np.float64] | tuple[NDArray[np.float64], NDArray[np.float64]]:
        """:math:`\\phi(x)` (and :math:`J_\\phi(x)`) at base coordinates ``x``.

        Parameters
        ----------
        x : array_like, shape (B, n) or (n,)
            Whitened Mandel coordinates of the base system.
        jacobian : bool

        Returns
        -------
        y : ndarray, shape (B, n) or (n,)
        J : ndarray, shape (B, n, n) or (n, n)
            Only with ``jacobian``; ``J[..., i, j]`` = d y_i / d x_j.
        """
        self._check_fitted()
        arr = np.asarray(x, dtype=np.float64)
        n = self._offset.shape[0]
        if arr.shape[-1:] != (n,) or arr.ndim > 2 or not np.all(np.isfinite(arr)):
            raise ValueError(
                f"x must be a finite array of shape (n,) or (B, n), n = {n}; "
                f"found shape {arr.shape}"
            )
        x2 = np.atleast_2d(arr)
        y, jac = nx.conditional(x2, self._forward, jacobian=jacobian)
        y = y - self._offset
        if self.residual:
            y = y + x2
            jac = None if jac is None else jac + np.eye(n)
        if arr.ndim == 1:
            y = y[0]
            jac = None if jac is None else jac[0]
        return (y, jac) if jacobian else y  # type: ignore[return-value]

    def _phi(self, s: NDArray[np.float64]) -> NDArray[np.float64]:
        y = nx.conditional(s, self._forward)[0] - self._offset
        return y + s if self.residual else y

    def _base_state(
        self, y: NDArray[np.float64]
    ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """``(s, r)`` with :math:`\\phi(s) + r = y` (class docstring, ``start_state``)."""
        if self.start_state == "identity":
            return y.copy(), y - self._phi(y[None])[0]
        if self.residual:
            guess = y - (nx.conditional(y[None], self._forward)[0][0] - self._offset)
        else:
            guess = nx.conditional(y[None], self._reverse)[0][0]
        s, _ = nx.invert(
            y,
            self._forward,
            self._offset,
            guess,
            max_iter=self.newton_max_iter,
            identity=self.residual,
        )
        candidates = [s, y]
        errors = [np.linalg.norm(self._phi(c[None])[0] - y) for c in candidates]
        s = candidates[int(np.argmin(errors))]
        return s, y - self._phi(s[None])[0]

    def tangent_velocity(
        self, X: ArrayLike, *, goal: ArrayLike | None = None
    ) -> NDArray[np.float64]:
        """:math:`\\dot y = J_\\phi(s) (-k s) - c k r` at the matrix ``X``.

        The base velocity pushed forward by the Jacobian of the
        diffeomorphism, in whitened Mandel coordinates at the goal.

        Parameters
        ----------
        X : array_like, shape (m, m)
            SPD matrix.
        goal : array_like, shape (m, m), optional
            ``goal_`` by default.

        Returns
        -------
        ndarray, shape (n,)
        """
        self._check_fitted()
        _, inv_root = self._goal_roots(goal, "goal")
        y = whitened_log(inv_root, self._spd(X, "X")[None])[0]
        s, r = self._base_state(y)
        _, jac = self.diffeomorphism(s, jacobian=True)
        return -self.gain_ * (jac @ s + self.remainder_decay * r)

    # ------------------------------------------------------------------ helpers

    def _spd(self, value: ArrayLike, name: str, *, batch: bool = False) -> NDArray[np.float64]:
        return check_matrix(value, name, self._m, batch=batch)

    def _goal_roots(
        self, goal: ArrayLike | None, name: str
    ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        if goal is None:
            return self._roots
        return sqrt_invsqrt(self._spd(goal, name), name)

    def _flow(
        self, s0: NDArray[np.float64], r0: NDArray[np.float64], elapsed: NDArray[np.float64]
    ) -> NDArray[np.float64]:
        """``y`` at the elapsed times, shape (T, n)."""
        decay = np.exp(-self.gain_ * elapsed)[:, None]
        return self._phi(decay * s0) + decay**self.remainder_decay * r0

    # ------------------------------------------------------------------ reproduction

    def reproduce(
        self,
        t: ArrayLike | None = None,
        *,
        start: ArrayLike | None = None,
        goal: ArrayLike | None = None,
        goal_switch: tuple[float, ArrayLike] | None = None,
    ) -> NDArray[np.float64]:
        """Integrate the system on the time grid ``t`` from ``start``.

        Parameters
        ----------
        t : array_like, shape (T,), optional
            Strictly increasing times; the rollout starts at ``t[0]`` and only
            the elapsed times ``t - t[0]`` matter. Default ``t_``.
        start : array_like, shape (m, m) or (B, m, m), optional
            ``start_`` by default; a batch gives a batch of rollouts.
        goal : array_like, shape (m, m), optional
            The attractor (class Notes); ``goal_`` by default.
        goal_switch : (float, array_like), optional
            ``(t_switch, new_goal)``: from the first grid time ``>= t_switch``
            the attractor is ``new_goal`` (the matrix at that time is kept and
            re-expressed at the new goal).

        Returns
        -------
        ndarray, shape (T, m, m) or (B, T, m, m)
            SPD matrices; the first is ``start``.
        """
        self._check_fitted()
        grid = self.t_ if t is None else check_times(t, "t")
        starts = self.start_ if start is None else self._spd(start, "start", batch=True)
        root, inv_root = self._goal_roots(goal, "goal")
        switch = None if goal_switch is None else self._parse_switch(goal_switch)
        batch = starts.ndim == 3
        out = np.stack(
            [
                self._rollout(x0, grid, root, inv_root, switch)
                for x0 in starts.reshape(-1, self._m, self._m)
            ]
        )
        return out if batch else out[0]

    def _rollout(
        self,
        x0: NDArray[np.float64],
        grid: NDArray[np.float64],
        root: NDArray[np.float64],
        inv_root: NDArray[np.float64],
        switch: tuple[float, NDArray[np.float64]] | None,
    ) -> NDArray[np.float64]:
        k = grid.size if switch is None else int(np.searchsorted(grid, switch[0], side="left"))
        s0, r0 = self._base_state(whitened_log(inv_root, x0[None])[0])
        first = whitened_exp(root, self._flow(s0, r0, grid[:k] - grid[0]))
        if k == grid.size:
            return first
        xk = whitened_exp(root, self._flow(s0, r0, grid[k : k + 1] - grid[0]))[0]
        root, inv_root = sqrt_invsqrt(switch[1], "goal_switch[1] (new_goal)")  # type: ignore[index]
        sk, rk = self._base_state(whitened_log(inv_root, xk[None])[0])
        second = whitened_exp(root, self._flow(sk, rk, grid[k:] - grid[k]))
        return np.concatenate([first, second])

    def _parse_switch(self, goal_switch: Any) -> tuple[float, NDArray[np.float64]]:
        t_switch, new_goal = parse_switch(goal_switch, self._m)
        if new_goal.ndim != 2:  # one rollout follows one attractor
            raise ValueError(
                f"goal_switch[1] (new_goal) must have shape ({self._m}, {self._m}); "
                f"found shape {new_goal.shape}"
            )
        return t_switch, new_goal

    # ------------------------------------------------------------------ online

    def reset(
        self, *, dt: float, goal: ArrayLike | None = None, start: ArrayLike | None = None
    ) -> None:
        """Start an online rollout with control period ``dt``.

        The successive :meth:`act` calls return what
        ``reproduce(dt * np.arange(T), start=start, goal=goal)`` returns, to
        round-off.
        """
        self._check_fitted()
        dt = positive_float(dt, "dt")
        root, inv_root = self._goal_roots(goal, "goal")
        x0 = self.start_ if start is None else self._spd(start, "start")
        s, r = self._base_state(whitened_log(inv_root, x0[None])[0])
        self._online = {
            "factor": math.exp(-self.gain_ * dt),
            "remainder_factor": math.exp(-self.remainder_decay * self.gain_ * dt),
            "roots": (root, inv_root),
            "s": s,
            "r": r,
        }

    def _state(self, what: str) -> dict[str, Any]:
        self._check_fitted()
        if getattr(self, "_online", None) is None:
            raise RuntimeError(f"call reset(dt=...) before {what}")
        return self._online  # type: ignore[return-value]

    def _current(self, state: dict[str, Any]) -> NDArray[np.float64]:
        y = self._phi(state["s"][None])[0] + state["r"]
        return whitened_exp(state["roots"][0], y[None])[0]

    def act(self, observation: ArrayLike | None = None) -> NDArray[np.float64]:
        """Return the matrix of the current control period and step on.

        ``observation`` is ignored (the environment does not observe the
        matrix); feed a measured or perturbed matrix back with :meth:`set_state`.
        """
        state = self._state("act")
        out = self._current(state)
        state["s"] = state["s"] * state["factor"]
        state["r"] = state["r"] * state["remainder_factor"]
        return out

    def set_state(self, X: ArrayLike) -> None:
        """Replace the current matrix of the online rollout (a perturbation).

        The base state is recomputed from ``X`` (:math:`s = \\phi^{-1}(y)`),
        so the rollout goes on from ``X`` to the goal.
        """
        state = self._state("set_state")
        y = whitened_log(state["roots"][1], self._spd(X, "X")[None])[0]
        state["s"], state["r"] = self._base_state(y)

    def set_goal(self, goal: ArrayLike) -> None:
        """Move the attractor of the online rollout to ``goal`` (class Notes)."""
        state = self._state("set_goal")
        current = self._current(state)
        state["roots"] = sqrt_invsqrt(self._spd(goal, "goal"), "goal")
        state["s"], state["r"] = self._base_state(whitened_log(state["roots"][1], current[None])[0])


def _label(params: dict[str, Any]) -> str:
    k = params.get("n_components")
    return "SDS-RM" if k is None else f"SDS-RM, {k} component{'s' * (k != 1)}"


register("sds-rm", SDSRM, label=_label, spec_param="n_components")
