"""Riemannian GMM/GMR on SPD manifolds (Jaquier & Calinon 2017) as a Policy."""

from __future__ import annotations

import os
import warnings
from collections.abc import Sequence
from typing import Any, ClassVar

import numpy as np
from numpy.typing import ArrayLike, NDArray

from methods.base import Policy, as_demonstrations
from methods.gmr.riemannian_gmm import (
    GMMParams,
    fit_gmm,
    gmr,
)
from methods.registry import register
from spd_envs import Demonstration
from spd_envs._validation import boolean, one_of, positive_float, positive_int, real_array
from spd_envs.demonstration import check_times
from spd_envs.manifold import check_spd

__all__ = ["GMRRegularizationWarning", "RiemannianGMR"]

_INITS = ("time", "kmeans")


class GMRRegularizationWarning(UserWarning):
    """``reg`` is not negligible against the time span of a state (see ``RiemannianGMR``)."""


class RiemannianGMR(Policy):
    """Gaussian mixture model and regression on :math:`\\mathbb{R} \\times \\mathcal{S}_{++}^m`.

    The baseline of the paper's Section IV-C: Jaquier & Calinon (IROS 2017,
    "Gaussian mixture regression on symmetric positive definite matrices
    manifolds"). A mixture of ``n_states`` Gaussians is fitted by EM to the
    joint samples :math:`(t, X)` of the demonstrations (time the input, the SPD
    matrix the output), each with a mean on the manifold and a covariance in
    the tangent space at that mean; the profile is the GMR conditional mean of
    :math:`X` given :math:`t`, computed iteratively on the manifold. The
    numerics and their equations are in :mod:`methods.gmr.riemannian_gmm`
    (:func:`~methods.gmr.riemannian_gmm.fit_gmm`, :func:`~methods.gmr.riemannian_gmm.gmr`).

    Tangent coordinates are whitened Mandel coordinates,
    :math:`\\mathrm{vec}(M^{-1/2} V M^{-1/2})` at a mean :math:`M`, orthonormal
    for the affine-invariant metric; covariances (``covariances_`` and the
    conditional covariance of :meth:`predict`) use them.

    Parameters
    ----------
    n_states : int, default 10
        Number of Gaussian components (the paper compares 1, 4, 7 and 10).
    max_iter : int, default 100
        Largest number of EM iterations.
    tol : float, default 1e-4
        EM stops when the average log-likelihood per sample changes by less.
    reg : float, default 1e-4
        Added to the diagonal of each tangent covariance (s² on the time
        entry, squared affine-invariant units on the SPD entries); needed for
        a single noiseless demonstration, whose samples lie on a curve. It is
        not scaled with the data: on the time entry it is in s², so the fit
        depends on the time unit once ``reg`` nears the squared time span of
        a state (with the paper's demonstration the mean Log-Euclidean error
        is 0.04 for durations of 0.4 to 40 s, 0.41 at 0.04 s). ``fit`` warns
        (:class:`GMRRegularizationWarning`) when ``reg`` exceeds a tenth of
        :math:`(T / K)^2`, :math:`T` the demonstrations' time span and
        :math:`K` = ``n_states``; lower ``reg`` or give times in seconds.
    init : {"time", "kmeans"}, default "time"
        Equal time bins, or scikit-learn k-means on standardized
        Log-Euclidean features seeded by ``random_state``.
    random_state : int, optional
        Seed of the k-means initialization (the only random draw).
    mean_max_iter : int, default 100
        Largest number of iterations (step trials) of each weighted Fréchet
        mean of the M-step (:func:`spd_envs.manifold.frechet_mean`, whose
        backtracking line search needs up to about 40 on spread components).
        If a mean of the initial M-step does not converge within it, ``fit``
        raises :class:`spd_envs.manifold.ConvergenceError`.
    mean_tol : float, default 1e-9
        Tolerance of the Fréchet means (Riemannian norm of the step).
    gmr_max_iter : int, default 50
        Largest number of GMR iterations at each query time.
    gmr_tol : float, default 1e-8
        GMR stops at a time when the Riemannian norm of its step is below
        (the iteration converges linearly, at a rate of about 1e-2 per step on
        the paper's profile, so the estimate is then within about 1e-10).

    Attributes
    ----------
    priors_ : ndarray, shape (K,)
    means_t_ : ndarray, shape (K,)
    means_X_ : ndarray, shape (K, m, m)
    covariances_ : ndarray, shape (K, 1 + m (m + 1) / 2, 1 + m (m + 1) / 2)
        Time first, then whitened Mandel coordinates at ``means_X_``.
    loglik_ : ndarray, shape ``(n_iter_ + 1,)``
        Average log-likelihood after the initialization and each EM
        iteration; non-decreasing up to round-off (generalized EM).
    n_iter_ : int
    converged_ : bool
    t_ : ndarray, shape (T,)
        Times of the first demonstration, the default grid of :meth:`reproduce`.

    The fitted attributes are the model's state: what is assigned to them
    (or changed in place) is what :meth:`predict`, :meth:`reproduce` and
    :meth:`act` run, validated whenever it changed (:attr:`params_`); saved
    files are validated the same way when loaded.

    Notes
    -----
    ``K`` is ``n_states`` unless a component lost all its samples during EM
    and was dropped (with a warning). Query times outside the training range
    are allowed: the responsibilities are computed in log space, so they go to
    the boundary component (far away, to the one with the widest time
    variance) and the mean follows that component's regression line along its
    geodesic, moving at the component's average rate (it does not hold the
    last demonstrated value). GMR has no goal: :meth:`set_goal` and the ``goal``
    arguments raise :class:`~methods.GoalSwitchingNotSupported`.
    """

    method: ClassVar[str] = "riemannian_gmr"
    supports_goal_switching: ClassVar[bool] = False
    _fitted_attributes: ClassVar[tuple[str, ...]] = (
        "priors_",
        "means_t_",
        "means_X_",
        "covariances_",
        "loglik_",
        "n_iter_",
        "converged_",
        "t_",
    )

    def __init__(
        self,
        n_states: int = 10,
        *,
        max_iter: int = 100,
        tol: float = 1e-4,
        reg: float = 1e-4,
        init: str = "time",
        random_state: int | None = None,
        mean_max_iter: int = 100,
        mean_tol: float = 1e-9,
        gmr_max_iter: int = 50,
        gmr_tol: float = 1e-8,
    ) -> None:
        self.n_states = n_states
        self.max_iter = max_iter
        self.tol = tol
        self.reg = reg
        self.init = init
        self.random_state = random_state
        self.mean_max_iter = mean_max_iter
        self.mean_tol = mean_tol
        self.gmr_max_iter = gmr_max_iter
        self.gmr_tol = gmr_tol

    # ------------------------------------------------------------------ learning

    def _check_params(self) -> None:
        positive_int(self.n_states, "n_states")
        positive_int(self.max_iter, "max_iter")
        positive_float(self.tol, "tol")
        positive_float(self.reg, "reg", allow_zero=True)
        one_of(self.init, "init", _INITS)
        if self.random_state is not None:
            positive_int(
                self.random_state, "random_state", minimum=0, remedy="or None (no seed)"
            )
        positive_int(self.mean_max_iter, "mean_max_iter")
        positive_float(self.mean_tol, "mean_tol")
        positive_int(self.gmr_max_iter, "gmr_max_iter")
        positive_float(self.gmr_tol, "gmr_tol")

    def fit(self, demos: Demonstration | Sequence[Demonstration]) -> RiemannianGMR:
        """Fit the mixture by EM to the pooled samples of the demonstrations.

        Parameters
        ----------
        demos : Demonstration or sequence of Demonstration
            One or several demonstrations (same matrix size); their samples are
            pooled, times taken as given (align them beforehand if needed).

        Returns
        -------
        self

        Raises
        ------
        ValueError
            On bad hyper-parameters, more states than samples, or a covariance
            that is not positive definite (increase ``reg``).
        """
        self._check_params()
        items = as_demonstrations(demos, min_samples=1)
        t = np.concatenate([d.t for d in items])
        X = np.concatenate([d.X for d in items])
        if self.n_states > t.size:
            raise ValueError(
                f"n_states must be <= the number of samples ({t.size} in all demos); "
                f"found {self.n_states} (use fewer states or more samples)"
            )
        width = (t.max() - t.min()) / self.n_states
        if self.reg > 0.1 * width**2:
            warnings.warn(
                f"reg = {self.reg:g} (s² on the time entry) exceeds a tenth of the squared "
                f"time span of a state, ({width:.3g} s)² / 10: the fit then depends on the "
                "time unit and smooths the profile; lower reg or give the times in seconds",
                GMRRegularizationWarning, stacklevel=2,
            )
        result = fit_gmm(
            t,
            X,
            self.n_states,
            max_iter=self.max_iter,
            tol=self.tol,
            reg=self.reg,
            init=self.init,
            random_state=self.random_state,
            mean_max_iter=self.mean_max_iter,
            mean_tol=self.mean_tol,
        )
        params = result.params
        self.priors_ = params.priors
        self.means_t_ = params.means_t
        self.means_X_ = params.means_X
        self.covariances_ = params.covariances
        self.loglik_ = result.loglik
        self.n_iter_ = result.n_iter
        self.converged_ = result.converged
        self.t_ = np.array(items[0].t)
        return self

    @property
    def params_(self) -> GMMParams:
        """The fitted parameters as one :class:`~methods.gmr.riemannian_gmm.GMMParams`.

        Built from the fitted attributes as they are now (assigned or edited
        in place), validated whenever they changed since the last call.

        Raises
        ------
        ValueError
            If an attribute has the wrong shape, is not finite, or a prior or
            covariance is not positive (definite).
        """
        self._check_fitted()
        current = tuple(getattr(self, name) for name in self._fitted_attributes)
        cached = self.__dict__.get("_validated")
        if cached is not None and all(_same(a, b) for a, b in zip(cached[0], current)):
            return cached[1]
        params, copies = self._validate_fitted()
        self._validated = (copies, params)
        return params

    def _validate_fitted(self) -> tuple[GMMParams, tuple]:
        """Check every fitted attribute; return the parameters and copies of all."""
        priors = real_array(self.priors_, "priors_")
        if priors.ndim != 1 or priors.size == 0:
            raise ValueError(f"priors_ must have shape (K,) with K >= 1; found {priors.shape}")
        k = priors.size
        if np.any(priors <= 0) or abs(priors.sum() - 1.0) > 1e-9 * k:
            raise ValueError(
                f"priors_ must be positive and sum to 1; found min {priors.min():.3g}, sum "
                f"{priors.sum():.12g} (normalize them, or drop empty components)"
            )
        means_t = real_array(self.means_t_, "means_t_")
        if means_t.shape != (k,):
            raise ValueError(
                f"means_t_ must have shape (K,) = ({k},), one per prior; found {means_t.shape}"
            )
        means_x = check_spd(real_array(self.means_X_, "means_X_"), "means_X_")
        if means_x.ndim != 3 or means_x.shape[0] != k:
            raise ValueError(
                f"means_X_ must have shape (K, m, m) with K = {k}; found {means_x.shape}"
            )
        m = means_x.shape[-1]
        d = 1 + m * (m + 1) // 2
        cov = real_array(self.covariances_, "covariances_")
        if cov.shape != (k, d, d):
            raise ValueError(
                f"covariances_ must have shape (K, d, d) = ({k}, {d}, {d}), d = 1 + m (m + 1) / 2 "
                f"for {m}x{m} means; found {cov.shape}"
            )
        cov = check_spd(cov, "covariances_")
        loglik = real_array(self.loglik_, "loglik_")
        n_iter = positive_int(self.n_iter_, "n_iter_", minimum=0)
        if loglik.shape != (n_iter + 1,):
            raise ValueError(
                f"loglik_ must have shape (n_iter_ + 1,); found n_iter_ = "
                f"{n_iter} and loglik_ of shape {loglik.shape}"
            )
        boolean(self.converged_, "converged_")
        t = check_times(real_array(self.t_, "t_"), "t_")
        params = GMMParams(priors, means_t, means_x, cov)
        copies = (priors, means_t, means_x, cov, loglik, int(n_iter), bool(self.converged_), t)
        return params, copies

    def _restore(self) -> None:
        """Validate the hyper-parameters and attributes read by :meth:`load`."""
        self._check_params()
        _ = self.params_

    def save(self, path: str | os.PathLike) -> None:
        """Write the fitted policy (validated first) to ``path``; see :meth:`Policy.save`."""
        self._restore()
        super().save(path)

    # ------------------------------------------------------------------ regression

    def predict(
        self, t: ArrayLike, *, return_cov: bool = False
    ) -> NDArray[np.float64] | tuple[NDArray[np.float64], NDArray[np.float64]]:
        """GMR conditional mean (and covariance) of the SPD output at times ``t``.

        Parameters
        ----------
        t : array_like, shape (T,) or scalar
            Query times; outside the training range allowed (class Notes).
        return_cov : bool
            Also return the conditional covariances, in whitened Mandel
            coordinates in the tangent space at each mean (``vec`` of
            :math:`\\hat X^{-1/2} V \\hat X^{-1/2}`); convert to plain Mandel
            coordinates with ``L = congruence_matrix(sqrtm(mean))``,
            ``L @ cov @ L.T`` (:mod:`methods.gmr.riemannian_gmm`).

        Returns
        -------
        mean : ndarray, shape (T, m, m)
        cov : ndarray, shape (T, n, n)
            Only with ``return_cov``.
        """
        params = self.params_
        self._check_params()
        times = _as_times(t)
        try:
            # overflow far outside the training range shows as NaN responsibilities
            with np.errstate(over="raise", invalid="raise", divide="raise"):
                mean, cov, _ = gmr(
                    times,
                    params,
                    max_iter=self.gmr_max_iter,
                    tol=self.gmr_tol,
                    return_cov=return_cov,
                )
            ok = np.all(np.isfinite(mean)) and (cov is None or np.all(np.isfinite(cov)))
        except (FloatingPointError, IndexError, np.linalg.LinAlgError):
            ok = False
        if not ok:
            lo, hi = float(self.t_[0]), float(self.t_[-1])
            far = float(np.max(np.maximum(lo - times, times - hi)))
            raise ValueError(
                f"t: the GMR prediction breaks down (overflow or loss of precision) at query "
                f"times up to {far:.3g} s outside the training range [{lo:g}, {hi:g}] s, "
                "where the regression line of the boundary component leaves the range of "
                "float64 SPD matrices; query times nearer the demonstrations"
            )
        return (mean, cov) if return_cov else mean

    def reproduce(
        self,
        t: ArrayLike | None = None,
        *,
        goal: ArrayLike | None = None,
        goal_switch: tuple[float, ArrayLike] | None = None,
    ) -> NDArray[np.float64]:
        """The GMR mean on ``t`` (the first demonstration's times by default).

        Raises
        ------
        GoalSwitchingNotSupported
            If ``goal`` or ``goal_switch`` is given: GMR has no goal.
        """
        if goal is not None:
            self._refuse_goal_switching("reproduce(goal=...)")
        if goal_switch is not None:
            self._refuse_goal_switching("reproduce(goal_switch=...)")
        self._check_fitted()
        if t is None:
            return self.predict(self.t_)
        times = _as_times(t)
        if not np.all(np.diff(times) > 0):
            raise ValueError(
                f"t must be strictly increasing (a time grid); found {times[:6].tolist()}"
                + ("..." if times.size > 6 else "")
            )
        return self.predict(times)

    # ------------------------------------------------------------------ online

    def reset(self, *, dt: float, goal: ArrayLike | None = None) -> None:
        """Start a rollout at the first demonstration's start time, period ``dt``.

        Raises
        ------
        GoalSwitchingNotSupported
            If ``goal`` is given.
        """
        if goal is not None:
            self._refuse_goal_switching("reset(goal=...)")
        _ = self.params_
        self._dt = positive_float(dt, "dt")
        self._step = 0

    def act(self, observation: ArrayLike | None = None) -> NDArray[np.float64]:
        """GMR mean at ``t_[0] + k dt`` for the k-th call since :meth:`reset`.

        ``observation`` is ignored: the policy is indexed by time only. The
        result equals ``reproduce(t_[0] + dt * arange(k + 1))[k]`` up to round-off.
        """
        self._check_fitted()
        if not hasattr(self, "_step"):
            raise RuntimeError("call reset(dt=...) before act()")
        time = self.t_[0] + self._step * self._dt
        self._step += 1
        return self.predict([time])[0]


def _as_times(t: ArrayLike) -> NDArray[np.float64]:
    try:
        times = np.asarray(t, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"t must be a real array of shape (T,); {exc}") from None
    if times.ndim == 0:
        times = times[None]
    if times.ndim != 1 or times.size == 0:
        raise ValueError(f"t must have shape (T,) with T >= 1; found shape {times.shape}")
    if not np.all(np.isfinite(times)):
        raise ValueError("t must be finite; found NaN or inf (query finite times)")
    return times


def _same(copy: object, value: object) -> bool:
    """Whether ``value`` still equals the validated ``copy`` (NaN never does)."""
    if type(value) is np.ndarray and value.shape == np.shape(copy):
        return value.dtype == np.asarray(copy).dtype and value.tobytes() == copy.tobytes()
    flags = (bool, np.bool_)
    if isinstance(value, flags) or isinstance(copy, flags):
        return isinstance(value, flags) and isinstance(copy, flags) and bool(value) == copy
    try:
        return bool(np.array_equal(copy, value))
    except (TypeError, ValueError):
        return False


def _label(params: dict[str, Any]) -> str:
    states = params.get("n_states")
    return "GMM/GMR" if states is None else f"GMM/GMR, {states} state{'s' * (states != 1)}"


register("gmr", RiemannianGMR, label=_label, spec_param="n_states")
