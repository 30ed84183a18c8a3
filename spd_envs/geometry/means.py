"""The weighted Fréchet (Karcher) mean under the affine-invariant metric, and
the convergence report and errors of the geometry's iterative algorithms.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import NamedTuple

import numpy as np
from numpy.typing import ArrayLike, NDArray

from spd_envs._validation import positive_float, positive_int, real_array
from spd_envs.geometry import spd2
from spd_envs.geometry.kernels import apply, apply_many, congruence, whitened_apply
from spd_envs.geometry.validation import check_spd

__all__ = [
    "ConvergenceWarning",
    "ConvergenceError",
    "FrechetMeanInfo",
    "frechet_mean",
]


class ConvergenceWarning(UserWarning):
    """An iterative geometric algorithm stopped at ``max_iter`` before ``tol``."""


class FrechetMeanInfo(NamedTuple):
    """Convergence report of :func:`frechet_mean` (with ``return_info=True``).

    Attributes
    ----------
    converged : ndarray of bool, shape (...)
        Whether each mean reached the tolerance.
    n_iter : int
        Iterations run (step trials, accepted or not).
    grad_norm : ndarray, shape (...)
        Final :math:`\\|\\sum_i w_i \\mathrm{logm}(M^{-1/2} X_i M^{-1/2})\\|_F`
        of each mean (half the Riemannian gradient norm of the cost).
    rms_distance : ndarray, shape (...)
        Final :math:`(\\sum_i w_i d_{AI}^2(M, X_i))^{1/2}`.
    """

    converged: NDArray[np.bool_]
    n_iter: int
    grad_norm: NDArray[np.float64]
    rms_distance: NDArray[np.float64]


class ConvergenceError(RuntimeError):
    """An iterative geometric algorithm stopped at ``max_iter`` before ``tol``."""


#: Sufficient-decrease constant of the backtracking line search (Armijo).
_ARMIJO = 1e-4


_TINY = np.finfo(float).tiny


_SQRT_EPS = float(np.sqrt(np.finfo(float).eps))


def _frechet_terms(
    x: NDArray[np.float64],
    root_x: NDArray[np.float64] | None,
    w: NDArray[np.float64],
    factor: NDArray[np.float64],
    log_det: NDArray[np.float64],
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """The step ``J``, the cost and the whitened logs of :func:`frechet_mean` at :math:`M = F F^T`.

    ``factor`` is ``F``, ``log_det`` is :math:`\\log\\det F` and ``root_x`` the
    square roots of the samples (for ``m >= 3``). Whitening by ``F`` instead of
    :math:`M^{1/2}` rotates ``J`` (:math:`F = M^{1/2} Q`, ``Q`` orthogonal) but
    changes neither its norm nor the cost, and the iterate stays positive
    definite by construction however ill-conditioned it is.
    """
    inv_f = np.linalg.inv(factor)[:, None]
    det = spd2.det_from_log(2.0 * log_det[:, None]) if x.shape[-1] == 2 else None
    (logs,) = whitened_apply(inv_f, det, x[None], (np.log,), "x", point_factor=root_x)
    step = np.einsum("kn,knij->kij", w, logs)
    cost = np.einsum("kn,knij,knij->k", w, logs, logs)
    return step, cost, logs


def frechet_descent(
    x: NDArray[np.float64],
    root_x: NDArray[np.float64] | None,
    w: NDArray[np.float64],
    factor: NDArray[np.float64],
    log_det: NDArray[np.float64],
    step: NDArray[np.float64],
    cost: NDArray[np.float64],
    logs: NDArray[np.float64] | None,
    *,
    max_iter: int,
    tol: float,
    terms: Callable[..., tuple[NDArray[np.float64], ...]] | None = None,
) -> tuple[NDArray[np.float64], ...]:
    """The line-searched Gauss-Newton iteration of :func:`frechet_mean` from :math:`M = F F^T`.

    Starts from ``factor`` ``F`` (shape (K, m, m)), ``log_det`` :math:`\\log\\det F`
    and the :func:`_frechet_terms` there (``step``, ``cost``, and ``logs``
    (K, N, m, m) or None), all on already-checked data, and returns
    ``(factor, log_det, step, cost, gnorm, done, n_iter, logs)`` at the last
    accepted iterates (``logs`` kept up to date only if given; the input arrays
    are updated in place). A caller that knows a point near the means (the
    previous means of an EM, say) starts there instead of at the Log-Euclidean
    mean. ``terms(w, factor, log_det)``, if given, replaces
    :func:`_frechet_terms` on the samples (the same step and cost; ``logs`` in
    the caller's own layout, batch first). Internal, as
    :mod:`spd_envs.geometry.kernels` (not part of :mod:`spd_envs.manifold`):
    the Riemannian GMM's M-step calls it.
    """
    gnorm = np.linalg.norm(step, axis=(-2, -1))
    t = np.ones(w.shape[0])
    done = gnorm <= tol * np.maximum(1.0, np.sqrt(cost))
    n_iter = 0
    while not np.all(done) and n_iter < max_iter:
        n_iter += 1
        k = np.flatnonzero(~done)
        # Exp_M(t F J F^T) = F expm(t J) F^T: the new factor is F expm(t J / 2)
        half = 0.5 * t[k, None, None] * step[k]
        t_factor = factor[k] @ apply(half, np.exp, positive=False)
        t_log_det = log_det[k] + np.trace(half, axis1=-2, axis2=-1)
        if terms is None:
            t_step, t_cost, t_logs = _frechet_terms(x, root_x, w[k], t_factor, t_log_det)
        else:
            t_step, t_cost, t_logs = terms(w[k], t_factor, t_log_det)
        t_gnorm = np.linalg.norm(t_step, axis=(-2, -1))
        # Near the mean f is flat to its round-off (which grows with the
        # conditioning of the whitened samples, ~1e-12 relative at cond 1e6):
        # within sqrt(eps) of f, a smaller gradient norm decides.
        slack = _SQRT_EPS * cost[k]
        accept = (t_cost <= cost[k] - 2.0 * _ARMIJO * t[k] * gnorm[k] ** 2) | (
            (t_cost <= cost[k] + slack) & (t_gnorm < gnorm[k])
        )
        # Curvature along J from the change of the gradient: J_t ~ (1 - t h) J,
        # so 1 / h is the step that zeroes the linear model.
        rho = np.einsum("kij,kij->k", t_step, step[k]) / np.maximum(gnorm[k] ** 2, _TINY)
        newton = t[k] / np.maximum(1.0 - rho, 0.25)
        a = k[accept]
        factor[a], log_det[a], step[a] = t_factor[accept], t_log_det[accept], t_step[accept]
        cost[a], gnorm[a] = t_cost[accept], t_gnorm[accept]
        if logs is not None:
            logs[a] = t_logs[accept]
        t[a] = np.minimum(1.0, newton[accept])
        r = k[~accept]
        t[r] = np.clip(newton[~accept], 0.1 * t[r], 0.5 * t[r])
        done = gnorm <= tol * np.maximum(1.0, np.sqrt(cost))
    return factor, log_det, step, cost, gnorm, done, n_iter, logs


def frechet_mean(
    x: ArrayLike,
    weights: ArrayLike | None = None,
    *,
    max_iter: int = 100,
    tol: float = 1e-10,
    return_info: bool = False,
) -> NDArray[np.float64] | tuple[NDArray[np.float64], FrechetMeanInfo]:
    """Weighted Fréchet (Karcher) mean under the affine-invariant metric.

    Minimizes :math:`f(M) = \\sum_i w_i\\, d_{AI}^2(M, X_i)` by Riemannian
    gradient descent with the Gauss-Newton direction (Pennec et al. 2006) and
    a backtracking line search, started at the weighted Log-Euclidean mean:

    .. math:: J = \\sum_i w_i\\, \\mathrm{logm}(M^{-1/2} X_i M^{-1/2}),\\qquad
              M \\leftarrow M^{1/2} \\mathrm{expm}(t J) M^{1/2},

    where :math:`-2 M^{1/2} J M^{1/2}` is the Riemannian gradient of ``f``.
    The step ``t`` starts at 1 (the plain Gauss-Newton step). A trial step is
    accepted when the Armijo condition :math:`f(M_t) \\le f(M) - 2 \\cdot
    10^{-4}\\, t \\|J\\|_F^2` holds or, within :math:`\\sqrt{\\epsilon}\\, f`
    of ``f`` (where ``f`` is flat to its round-off), when
    :math:`\\|J_t\\|_F < \\|J\\|_F`. The next trial step zeroes the secant
    model :math:`J_t \\approx (1 - t h) J` along the step: at most 1 after an
    accepted step, in ``[t/10, t/2]`` after a refused one. The unit step alone
    diverges on spread samples; with the line search no accepted step
    increases ``f`` beyond its round-off.
    Iterations stop when :math:`\\|J\\|_F \\le \\mathrm{tol}\\,
    \\max(1, \\sqrt{f(M)})`, a tolerance relative to the root-mean-square
    distance of the samples (see "Fréchet mean" in docs/conventions.md).

    ``J`` and ``f`` are needed to ``1e-10`` however far a lightly weighted
    sample lies: its whitened matrix :math:`F^{-1} X_i F^{-T}` may have a
    condition number of ``1e12`` (samples and mean at ``1e6``), whose smallest
    eigenvalue ``eigh`` resolves only to ``1e-4``. Such matrices are decomposed
    from the SVD of :math:`F^{-1} X_i^{1/2}` instead (see
    :func:`affine_invariant`), so the line search and the stopping test see
    ``f`` and ``J``, not their round-off.

    Parameters
    ----------
    x : array_like, shape (N, m, m)
        SPD samples.
    weights : array_like, shape (N,) or (..., N), optional
        Non-negative weights, normalized to sum to one along the last axis; each
        row of a ``(..., N)`` array gives one mean (one per mixture component,
        say), all computed in one batched iteration. Uniform by default.
    max_iter : int
        Largest number of iterations (step trials), >= 1.
    tol : float
        Relative tolerance on :math:`\\|J\\|_F`, > 0.
    return_info : bool
        Return a :class:`FrechetMeanInfo` beside the mean instead of raising
        when a mean does not converge; the caller then checks
        ``info.converged``.

    Returns
    -------
    mean : ndarray, shape (m, m) or (..., m, m)
    info : FrechetMeanInfo
        Only with ``return_info=True``.

    Raises
    ------
    ConvergenceError
        Without ``return_info``, if a mean does not reach ``tol`` within
        ``max_iter`` iterations.
    ValueError
        On invalid samples, weights or settings.
    """
    x = check_spd(x, "x")
    if x.ndim != 3 or x.shape[0] == 0:
        raise ValueError(f"x must have shape (N, m, m) with N >= 1; found {x.shape}")
    n, m = x.shape[0], x.shape[-1]
    if weights is None:
        w = np.full(n, 1.0 / n)
    else:
        w = real_array(weights, "weights", finite=False, copy=False)
        if w.ndim == 0 or w.shape[-1] != n:
            raise ValueError(
                f"weights must have shape (N,) or (..., N) with N = {n}; found {w.shape}"
            )
        if not np.all(np.isfinite(w)) or np.any(w < 0):
            raise ValueError("weights must be finite and non-negative")
        total = w.sum(axis=-1, keepdims=True)
        if np.any(total <= 0):
            raise ValueError("weights must have a positive sum along the last axis")
        w = w / total
    max_iter = positive_int(max_iter, "max_iter", remedy="the default is 100")
    tol = positive_float(tol, "tol", remedy="a relative gradient-norm tolerance, e.g. 1e-10")

    batch = w.shape[:-1]
    w = w.reshape(-1, n)
    log_x, root_x = apply_many(x, (np.log, np.sqrt))
    root_x = None if m == 2 else root_x
    mean_log = np.einsum("kn,nij->kij", w, log_x)
    factor = apply(0.5 * mean_log, np.exp, positive=False)
    log_det = 0.5 * np.trace(mean_log, axis1=-2, axis2=-1)
    step, cost, _ = _frechet_terms(x, root_x, w, factor, log_det)
    factor, _, _, cost, gnorm, done, n_iter, _ = frechet_descent(
        x, root_x, w, factor, log_det, step, cost, None, max_iter=max_iter, tol=tol
    )
    mean = congruence(factor, np.eye(m)).reshape(batch + (m, m))
    info = FrechetMeanInfo(
        done.reshape(batch), n_iter, gnorm.reshape(batch), np.sqrt(cost).reshape(batch)
    )
    if return_info:
        return mean, info
    if not np.all(done):
        worst = float(np.max(gnorm / np.maximum(1.0, np.sqrt(cost))))
        raise ConvergenceError(
            f"frechet_mean did not reach tol={tol:g} in max_iter={max_iter} iterations "
            f"(relative gradient norm {worst:.3g}); increase max_iter or tol, or pass "
            "return_info=True to accept the inexact mean"
        )
    return mean
