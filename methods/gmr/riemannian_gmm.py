"""Numerics of the Riemannian GMM/GMR on :math:`\\mathbb{R} \\times \\mathcal{S}_{++}^m`.

Gaussian mixture model and regression of Jaquier & Calinon (IROS 2017,
"Gaussian mixture regression on symmetric positive definite matrices
manifolds"), with time as the input and an SPD matrix as the output. Free
functions over batches; :class:`methods.RiemannianGMR` is the thin class on top.

Coordinates
-----------
Component ``k`` has a mean :math:`(\\mu_k, M_k)` (a time and an SPD matrix), a
covariance :math:`\\Sigma_k` of size ``d = 1 + n`` (``n = m (m + 1) / 2``) and a
prior :math:`\\pi_k`. A sample :math:`(t, X)` is represented in the tangent
space at the mean by

.. math:: u_k(t, X) = \\big(t - \\mu_k,\\;
          \\mathrm{vec}(M_k^{-1/2}\\, \\mathrm{Log}_{M_k}(X)\\, M_k^{-1/2})\\big)
          = \\big(t - \\mu_k,\\; \\mathrm{vec}\\,\\mathrm{logm}(M_k^{-1/2} X M_k^{-1/2})\\big),

time first, then the *whitened* Mandel coordinates of the Log map (``vec`` of
:mod:`spd_envs.manifold`). Whitened coordinates are orthonormal for the
affine-invariant metric at :math:`M_k`, so the Euclidean norm of ``u`` is the
Riemannian one, covariances of different components are comparable, the model
is invariant under congruence :math:`X \\mapsto A X A^T`, and parallel transport
between tangent spaces is an orthogonal congruence (see :func:`gmr`). The
plain Mandel coordinates ``vec(Log_M(X))`` used by the published MATLAB code
differ by the linear map :math:`V \\mapsto M^{1/2} V M^{1/2}`
(:func:`congruence_matrix` of :math:`M^{1/2}` converts), which leaves the
Mahalanobis distances and the GMR mean unchanged and only adds the term
:math:`-\\tfrac{m+1}{2} \\log\\det M_k` to each component's log-density.

The density of a component is the Gaussian of the tangent vector,
:math:`\\mathcal{N}(u_k; 0, \\Sigma_k)`, without the Jacobian of the Exp map
(the usual approximation of the Riemannian normal law, as in the paper).
"""

from __future__ import annotations

import warnings
from typing import NamedTuple

import numpy as np
from numpy.typing import ArrayLike, NDArray

from spd_envs._validation import positive_float, positive_int
from spd_envs.geometry import spd2
from spd_envs.geometry.kernels import (
    apply,
    apply_many,
    congruence,
    inv_sqrt,
    mat,
    sqrt_invsqrt,
    vec,
    whitened_apply,
    whitened_log,
)
from spd_envs.geometry.kernels import congruence_matrix as kernel_congruence_matrix
from spd_envs.geometry.means import frechet_descent
from spd_envs.manifold import (
    ConvergenceError,
    ConvergenceWarning,
    check_spd,
    congruence_matrix,
    frechet_mean,
)

__all__ = [
    "GMMParams",
    "GMMFit",
    "EmptyComponentWarning",
    "congruence_matrix",
    "tangent_coordinates",
    "log_gaussian",
    "e_step",
    "m_step",
    "init_responsibilities",
    "fit_gmm",
    "time_responsibilities",
    "gmr",
]

#: A component whose total responsibility is below ``EMPTY_WEIGHT * N`` is empty.
EMPTY_WEIGHT = 1e-10

_LOG_2PI = np.log(2.0 * np.pi)
_LOG_2 = np.log(2.0)

#: Time responsibilities at or below this are skipped in the GMR sum.
_H_MIN = 1e-16


class EmptyComponentWarning(UserWarning):
    """A mixture component lost all its samples and was dropped."""


class GMMParams(NamedTuple):
    """Parameters of a mixture on :math:`\\mathbb{R} \\times \\mathcal{S}_{++}^m`.

    Attributes
    ----------
    priors : ndarray, shape (K,)
        Mixing weights, summing to one.
    means_t : ndarray, shape (K,)
        Time part of the means.
    means_X : ndarray, shape (K, m, m)
        SPD part of the means.
    covariances : ndarray, shape (K, d, d)
        Covariances in the tangent space at each mean, coordinates
        ``(t, whitened Mandel)`` (module docstring), ``d = 1 + m (m + 1) / 2``.
    """

    priors: NDArray[np.float64]
    means_t: NDArray[np.float64]
    means_X: NDArray[np.float64]
    covariances: NDArray[np.float64]


class GMMFit(NamedTuple):
    """Result of :func:`fit_gmm`.

    Attributes
    ----------
    params : GMMParams
    loglik : ndarray, shape (n_iter + 1,)
        Average log-likelihood per sample after the initialization and after
        each EM iteration; the last entry is that of ``params``.
    n_iter : int
        Number of EM iterations run.
    converged : bool
        Whether the change of ``loglik`` fell below ``tol`` before ``max_iter``.
    """

    params: GMMParams
    loglik: NDArray[np.float64]
    n_iter: int
    converged: bool


# ---------------------------------------------------------------------------
# Validation
# ---------------------------------------------------------------------------


def _check_data(t: ArrayLike, X: ArrayLike) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    t = np.asarray(t, dtype=np.float64)
    if t.ndim != 1 or t.size == 0:
        raise ValueError(f"t must have shape (N,) with N >= 1; found shape {t.shape}")
    if not np.all(np.isfinite(t)):
        raise ValueError(
            f"t must be finite; found NaN or inf at index {int(np.flatnonzero(~np.isfinite(t))[0])}"
        )
    X = check_spd(X, "X")
    if X.ndim != 3 or X.shape[0] != t.size:
        raise ValueError(
            f"X must have shape (N, m, m) with N = {t.size} (one matrix per time in t); "
            f"found shape {X.shape}"
        )
    return t, X


def tangent_coordinates(
    t: NDArray[np.float64],
    X: NDArray[np.float64],
    means_t: NDArray[np.float64],
    means_X: NDArray[np.float64],
) -> NDArray[np.float64]:
    """Samples in the tangent space at each mean, whitened Mandel coordinates.

    .. math:: u_{kn} = \\big(t_n - \\mu_k,\\;
              \\mathrm{vec}\\,\\mathrm{logm}(M_k^{-1/2} X_n M_k^{-1/2})\\big)

    Parameters
    ----------
    t : ndarray, shape (N,)
    X : ndarray, shape (N, m, m)
        SPD samples (not validated here).
    means_t : ndarray, shape (K,)
    means_X : ndarray, shape (K, m, m)

    Returns
    -------
    ndarray, shape (K, N, 1 + m (m + 1) / 2)
    """
    _, inv_root = sqrt_invsqrt(means_X, "means_X")
    logs = whitened_log(inv_root[:, None], X[None])
    dt = t[None, :] - means_t[:, None]
    return np.concatenate([dt[..., None], logs], axis=-1)


def _cholesky(covariances: NDArray[np.float64]) -> NDArray[np.float64]:
    try:
        return np.linalg.cholesky(covariances)
    except np.linalg.LinAlgError:
        raise ValueError(
            "a component covariance is not positive definite (Cholesky failed); "
            "increase reg (a diagonal loading of the tangent covariances)"
        ) from None


def log_gaussian(u: NDArray[np.float64], covariances: NDArray[np.float64]) -> NDArray[np.float64]:
    """Log-density of zero-mean Gaussians, by Cholesky factors.

    .. math:: \\log \\mathcal{N}(u; 0, \\Sigma) = -\\tfrac12 \\big(d \\log 2\\pi
              + 2 \\textstyle\\sum_i \\log L_{ii} + \\|L^{-1} u\\|^2\\big),
              \\quad \\Sigma = L L^T

    Parameters
    ----------
    u : ndarray, shape (K, N, d)
    covariances : ndarray, shape (K, d, d)

    Returns
    -------
    ndarray, shape (N, K)

    Raises
    ------
    ValueError
        If a covariance is not positive definite.
    """
    chol = _cholesky(covariances)
    inv_chol = np.linalg.inv(chol)
    z = np.einsum("kij,knj->kni", inv_chol, u)
    log_det = 2.0 * np.log(np.diagonal(chol, axis1=-2, axis2=-1)).sum(axis=-1)
    d = u.shape[-1]
    return (-0.5 * (d * _LOG_2PI + log_det[:, None] + np.einsum("kni,kni->kn", z, z))).T


def e_step(
    t: NDArray[np.float64],
    X: NDArray[np.float64],
    params: GMMParams,
    u: NDArray[np.float64] | None = None,
) -> tuple[float, NDArray[np.float64], NDArray[np.float64]]:
    """Expectation step in log space.

    .. math:: \\log p(t_n, X_n) = \\mathrm{logsumexp}_k\\big(\\log \\pi_k
              + \\log \\mathcal{N}(u_{kn}; 0, \\Sigma_k)\\big), \\quad
              r_{nk} = \\exp\\big(\\log \\pi_k + \\log \\mathcal{N}_{kn}
              - \\log p(t_n, X_n)\\big)

    Parameters
    ----------
    t, X
        Samples, as in :func:`tangent_coordinates`.
    params : GMMParams
    u : ndarray, shape (K, N, d), optional
        The samples' :func:`tangent_coordinates` at ``params``' means, when
        already known (as after :func:`m_step`).

    Returns
    -------
    avg_loglik : float
        Mean of :math:`\\log p(t_n, X_n)` over the samples.
    resp : ndarray, shape (N, K)
        Responsibilities, rows summing to one.
    log_prob : ndarray, shape (N,)
        Per-sample log-likelihood.
    """
    if u is None:
        u = tangent_coordinates(t, X, params.means_t, params.means_X)
    with np.errstate(divide="ignore"):
        log_joint = log_gaussian(u, params.covariances) + np.log(params.priors)
    log_prob, resp = _normalized(log_joint)
    return float(log_prob.mean()), resp, log_prob


def _normalized(
    log_w: NDArray[np.float64],
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """``logsumexp`` of the rows of ``log_w`` (N, K) and the normalized weights, one exp.

    With :math:`a_n = \\max_k \\log w_{nk}` (0 for a row of ``-inf``):
    :math:`\\log \\sum_k w_{nk} = a_n + \\log \\sum_k e^{\\log w_{nk} - a_n}` and the
    weights :math:`e^{\\log w_{nk} - a_n} / \\sum_k e^{\\log w_{nk} - a_n}`; every
    row has a term equal to 1, so nothing underflows to an all-zero row.
    """
    top = log_w.max(axis=1, keepdims=True)
    top[np.isneginf(top)] = 0.0
    shifted = np.exp(log_w - top)
    total = shifted.sum(axis=1, keepdims=True)
    with np.errstate(divide="ignore"):
        log_total = np.log(total[:, 0]) + top[:, 0]
    return log_total, shifted / total


# ---------------------------------------------------------------------------
# M-step
# ---------------------------------------------------------------------------


def m_step(
    t: NDArray[np.float64],
    X: NDArray[np.float64],
    resp: NDArray[np.float64],
    *,
    reg: float,
    mean_max_iter: int = 100,
    mean_tol: float = 1e-9,
    previous: tuple[GMMParams, NDArray[np.float64]] | None = None,
) -> tuple[GMMParams, NDArray[np.bool_], NDArray[np.float64]]:
    """Maximization step: priors, weighted Fréchet means, tangent covariances.

    .. math:: N_k = \\sum_n r_{nk}, \\quad \\pi_k = N_k / N, \\quad
              \\mu_k = \\textstyle\\sum_n r_{nk} t_n / N_k, \\quad
              M_k = \\arg\\min_M \\sum_n r_{nk}\\, d_{AI}^2(M, X_n),

    .. math:: \\Sigma_k = \\frac{1}{N_k} \\sum_n r_{nk}\\, u_{kn} u_{kn}^T
              + \\mathrm{reg}\\; I_d,

    with :math:`u_{kn}` the tangent coordinates at the new mean
    (:func:`tangent_coordinates`) and :math:`M_k` from
    :func:`spd_envs.manifold.frechet_mean` (line-searched Gauss-Newton, all
    components in one batched call; for 2x2 samples the same iteration on Mandel
    vectors, :func:`_frechet_means_2x2`; for larger ones, given ``previous``,
    started at the previous means, see :func:`_warm_frechet_means`). ``reg``
    loads the diagonal, as ``reg_covar`` in scikit-learn: in s² on the time
    entry and in squared affine-invariant units (dimensionless, whitened
    coordinates) on the SPD entries.

    The Fréchet mean minimizes the weighted sum of squared distances, which
    maximizes the expected complete-data log-likelihood :math:`Q_k` only in the
    flat limit, and on samples along a curve (a single noiseless demonstration)
    the tangent variance across the curve is tiny, so the difference can lower
    the likelihood; so can the diagonal loading, since :math:`S_k + \\mathrm{reg}\\,I`
    does not maximize :math:`Q_k` when ``reg`` is not negligible against the
    scatter :math:`S_k` (scikit-learn's ``reg_covar`` has the same property).
    Given ``previous`` (the parameters and tangent coordinates of the E-step
    that produced ``resp``), each component therefore keeps the candidate of
    largest :math:`Q_k` among {new, previous} mean x {refitted, previous}
    covariance, preferring the plain EM update on ties (see ``_safeguard``). This
    makes the iteration a generalized EM, whose likelihood
    cannot decrease (Dempster, Laird & Rubin 1977, Thm. 1).

    Components with :math:`N_k < 10^{-10} N` are dropped with an
    :class:`EmptyComponentWarning` (their prior is zero, so the likelihood is
    unchanged).

    Parameters
    ----------
    t, X
        Samples, as in :func:`tangent_coordinates`.
    resp : ndarray, shape (N, K)
        Responsibilities.
    reg : float
        Diagonal loading, >= 0.
    mean_max_iter, mean_tol
        Settings of :func:`spd_envs.manifold.frechet_mean` (a line-searched
        Gauss-Newton descent). With ``previous``, a mean that has not reached
        ``mean_tol`` is still a descent step of the Fréchet cost and the
        safeguard below keeps the expected log-likelihood from decreasing
        (generalized EM); without ``previous`` it raises.
    previous : (GMMParams, ndarray of shape (K, N, d)), optional
        Enables the safeguard above.

    Returns
    -------
    params : GMMParams
    kept : ndarray of bool, shape (K,)
        Which of the input columns of ``resp`` survive.
    u : ndarray, shape (K', N, d)
        Tangent coordinates of the samples at the new means.
    """
    n = t.size
    resp, nk, kept = _drop_empty(resp)
    weights = resp.T / nk[:, None]
    means_t = weights @ t
    if X.shape[-1] == 2:
        means_X, logs, done, residual = _frechet_means_2x2(X, weights, mean_max_iter, mean_tol)
        if previous is None:
            _refuse_unconverged(done, residual, mean_max_iter, mean_tol)
        u = np.concatenate([(t[None, :] - means_t[:, None])[..., None], logs], axis=-1)
    elif previous is None:
        means_X, info = frechet_mean(
            X, weights, max_iter=mean_max_iter, tol=mean_tol, return_info=True
        )
        _refuse_unconverged(info.converged, info.grad_norm / np.maximum(1.0, info.rms_distance),
                            mean_max_iter, mean_tol)
        u = tangent_coordinates(t, X, means_t, means_X)
    else:
        old, u_old = previous
        means_X, logs = _warm_frechet_means(
            X, weights, old.means_X[kept], u_old[kept], mean_max_iter, mean_tol
        )
        u = np.concatenate([(t[None, :] - means_t[:, None])[..., None], logs], axis=-1)
    scatter = _scatter(weights, u)
    covariances = scatter + reg * np.eye(u.shape[-1])
    if previous is not None:
        means_t, means_X, covariances, u, _ = _safeguard(
            weights, reg, (means_t, means_X, covariances, u), scatter, previous, kept
        )
    return GMMParams(nk / n, means_t, means_X, covariances), kept, u


def _drop_empty(
    resp: NDArray[np.float64],
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.bool_]]:
    """The columns of ``resp`` (N, K) of total at least ``EMPTY_WEIGHT * N``, their totals
    :math:`N_k`, and which they are; an :class:`EmptyComponentWarning` if any is dropped."""
    nk = resp.sum(axis=0)
    kept = nk >= EMPTY_WEIGHT * resp.shape[0]
    if not np.all(kept):
        warnings.warn(
            f"mixture components {np.flatnonzero(~kept).tolist()} have no samples left "
            f"(total responsibility < {EMPTY_WEIGHT:g} N) and were dropped; "
            f"{int(kept.sum())} remain (use fewer states or another init)",
            EmptyComponentWarning,
            stacklevel=4,
        )
        resp, nk = resp[:, kept], nk[kept]
    return resp, nk, kept


def _warm_frechet_means(
    X: NDArray[np.float64],
    weights: NDArray[np.float64],
    start: NDArray[np.float64],
    u_start: NDArray[np.float64],
    max_iter: int,
    tol: float,
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    r"""Weighted Fréchet means started at the previous means; and the samples' whitened logs.

    The Gauss-Newton iteration of :func:`spd_envs.manifold.frechet_mean`
    started at :math:`M^{(0)}_k` = ``start`` (factor :math:`F = (M^{(0)}_k)^{1/2}`),
    whose step and cost come free from the tangent coordinates ``u_start``
    there: :math:`J = \sum_n w_{kn}\, \mathrm{mat}(u_{kn})`, :math:`f = \sum_n
    w_{kn} \|u_{kn}\|^2`. It stops at the same tolerance, so it reaches the
    same mean, in fewer steps when the means move little (late EM iterations).
    The whitened logs :math:`L_F` at the final factor :math:`F = M^{1/2} Q`
    (``Q`` orthogonal) give the tangent coordinates at the mean without another
    decomposition of the samples: :math:`\mathrm{logm}(M^{-1/2} X M^{-1/2}) =
    Q L_F Q^T`.

    Returns
    -------
    means : ndarray, shape (K, m, m)
    logs : ndarray, shape (K, N, m (m + 1) / 2)
        ``vec logm(M_k^{-1/2} X_n M_k^{-1/2})``.
    """
    m = X.shape[-1]
    factor = apply(start, np.sqrt, name="means_X")
    log_det = 0.5 * np.linalg.slogdet(start)[1]
    logs = mat(u_start[..., 1:], m)
    step = np.einsum("kn,knij->kij", weights, logs)
    cost = np.einsum("kn,kn->k", weights, np.sum(u_start[..., 1:] ** 2, axis=-1))
    root_x = None if m == 2 else apply(X, np.sqrt, name="X")
    factor, *_, logs = frechet_descent(
        X, root_x, weights, factor, log_det, step, cost, logs, max_iter=max_iter, tol=tol
    )
    means = congruence(factor, np.eye(m))
    _, inv_root = sqrt_invsqrt(means, "means_X")
    return means, vec(congruence((inv_root @ factor)[:, None], logs))


def _refuse_unconverged(
    done: NDArray[np.bool_], residual: NDArray[np.float64], max_iter: int, tol: float
) -> None:
    """The ConvergenceError of an M-step without previous parameters (nothing safeguards it)."""
    if not np.all(done):
        bad = np.flatnonzero(~done).tolist()
        raise ConvergenceError(
            f"the Fréchet means of mixture components {bad} did not converge in "
            f"mean_max_iter={max_iter} iterations (relative gradient norm "
            f"{float(np.max(residual)):.3g} > mean_tol={tol:g}); increase mean_max_iter "
            "or mean_tol"
        )


def _frechet_means_2x2(
    X: NDArray[np.float64], weights: NDArray[np.float64], max_iter: int, tol: float
) -> tuple[NDArray[np.float64], ...]:
    r"""The weighted Fréchet means of 2x2 samples and the samples' whitened logs there.

    The iteration of :func:`spd_envs.manifold.frechet_mean` (from the weighted
    Log-Euclidean mean, same steps, same stopping test), its logs
    :math:`\mathrm{vec}\,\mathrm{logm}(F^{-1} X F^{-T})` kept as Mandel vectors
    from :func:`spd_envs.geometry.spd2.log_congruent` (the congruence as one
    (3, 3) matrix per component, :math:`\det(F^{-1} X F^{-T}) = \det X / \det F^2`);
    the final rotation :math:`Q = M^{-1/2} F` acts on them as its congruence
    matrix, which gives the tangent coordinates at the means
    (:func:`_warm_frechet_means`).

    Returns
    -------
    means : ndarray, shape (K, 2, 2)
    logs : ndarray, shape (K, N, 3)
        ``vec logm(M_k^{-1/2} X_n M_k^{-1/2})``.
    done : ndarray of bool, shape (K,)
        Which means reached ``tol``.
    residual : ndarray, shape (K,)
        Their relative gradient norms.
    """
    x_vec = np.ascontiguousarray(vec(X).T)
    mantissa, exponent = spd2.det(X)
    log_det_x = np.log(mantissa) + exponent * _LOG_2

    def terms(
        w: NDArray[np.float64], f: NDArray[np.float64], log_det_f: NDArray[np.float64]
    ) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
        logs = spd2.log_congruent(
            kernel_congruence_matrix(np.linalg.inv(f)), x_vec, log_det_x - 2.0 * log_det_f[:, None]
        )
        weighted = logs @ w[:, :, None]
        cost = np.sum(logs * logs, axis=1)[:, None, :] @ w[:, :, None]
        return mat(weighted[..., 0], 2), cost[:, 0, 0], logs

    w = weights / weights.sum(axis=-1, keepdims=True)
    mean_log = np.einsum("kn,nij->kij", w, apply(X, np.log, name="X"))
    factor = apply(0.5 * mean_log, np.exp, positive=False)
    log_det = 0.5 * np.trace(mean_log, axis1=-2, axis2=-1)
    step, cost, logs = terms(w, factor, log_det)
    factor, _, _, cost, gnorm, done, _, logs = frechet_descent(
        X, None, w, factor, log_det, step, cost, logs, max_iter=max_iter, tol=tol, terms=terms
    )
    means = congruence(factor, np.eye(2))
    _, inv_root = sqrt_invsqrt(means, "means_X")
    rotated = kernel_congruence_matrix(inv_root @ factor) @ logs
    return (means, np.swapaxes(rotated, -1, -2), done,
            gnorm / np.maximum(1.0, np.sqrt(cost)))


def _safeguard(
    weights: NDArray[np.float64],
    reg: float,
    candidate: tuple[NDArray[np.float64], ...],
    scatter: NDArray[np.float64],
    previous: tuple[GMMParams, NDArray[np.float64]],
    kept: NDArray[np.bool_],
) -> tuple[NDArray[np.float64], ...]:
    """Keep, per component, the candidate of largest :math:`Q_k`.

    Candidates, in order of preference on ties: the Fréchet mean with its
    refitted covariance (plain EM), the Fréchet mean with the previous
    covariance, the previous mean with the covariance refitted there, and the
    previous parameters. The last one guarantees that :math:`Q_k` does not
    decrease, hence (generalized EM) the likelihood either. ``scatter`` is the
    unloaded scatter :math:`S_k` at the Fréchet mean; :math:`Q_k` of each
    candidate comes from the scatters in closed form
    (:func:`_expected_log_gaussian`). Returns the chosen means, covariances and
    tangent coordinates, and which components went back to the previous mean.
    """
    means_t, means_X, cov_new, u = (np.array(a) for a in candidate)
    old, u_old = previous
    u_old = u_old[kept]
    old_t, old_X, old_cov = old.means_t[kept], old.means_X[kept], old.covariances[kept]
    covariances, back = _safeguard_choice(reg, scatter, _scatter(weights, u_old), cov_new, old_cov)
    means_t = np.where(back, old_t, means_t)
    means_X = np.where(back[:, None, None], old_X, means_X)
    u = np.where(back[:, None, None], u_old, u)
    return means_t, means_X, covariances, u, back


def _safeguard_choice(
    reg: float,
    scatter: NDArray[np.float64],
    scatter_old: NDArray[np.float64],
    cov_new: NDArray[np.float64],
    old_cov: NDArray[np.float64],
) -> tuple[NDArray[np.float64], NDArray[np.bool_]]:
    """The covariances :func:`_safeguard` keeps and which components go back to their
    previous means, from the unloaded scatters at the Fréchet and the previous means."""
    k, d = scatter.shape[:2]
    refit_cov = scatter_old + reg * np.eye(d)
    covs = np.stack((cov_new, old_cov, refit_cov, old_cov))
    scatters = np.stack((scatter, scatter, scatter_old, scatter_old))
    q = _expected_log_gaussian(scatters.reshape(-1, d, d), covs.reshape(-1, d, d)).reshape(4, k)
    choice = np.argmax(q, axis=0)  # the first maximum on ties
    return covs[choice, np.arange(k)], choice >= 2


def _scatter(weights: NDArray[np.float64], u: NDArray[np.float64]) -> NDArray[np.float64]:
    r""":math:`S_k = \sum_n w_{kn} u_{kn} u_{kn}^T`, shape (K, d, d)."""
    return np.swapaxes(u * weights[..., None], -1, -2) @ u


def _expected_log_gaussian(
    scatter: NDArray[np.float64], covariances: NDArray[np.float64]
) -> NDArray[np.float64]:
    r"""Expected log-density of zero-mean Gaussians from the weighted scatter, shape (K,).

    .. math:: \sum_n w_{kn} \log \mathcal{N}(u_{kn}; 0, \Sigma_k) =
              -\tfrac12 \big(d \log 2\pi + \log\det \Sigma_k
              + \mathrm{tr}(\Sigma_k^{-1} S_k)\big), \quad
              S_k = \textstyle\sum_n w_{kn} u_{kn} u_{kn}^T,

    for weights summing to one over ``n``: one ``d x d`` solve per component
    instead of a pass over the samples.
    """
    chol = _cholesky(covariances)
    inv_chol = np.linalg.inv(chol)
    trace = np.einsum("kij,kjl,kil->k", inv_chol, scatter, inv_chol)
    log_det = 2.0 * np.log(np.diagonal(chol, axis1=-2, axis2=-1)).sum(axis=-1)
    return -0.5 * (scatter.shape[-1] * _LOG_2PI + log_det + trace)


# ---------------------------------------------------------------------------
# EM on the pairs that matter (m >= 3)
# ---------------------------------------------------------------------------

#: Responsibilities at or below this are left out of the M-step of :func:`fit_gmm`.
R_MIN = 1e-20
#: The E-step of :func:`fit_gmm` skips a (component, sample) pair whose
#: log-density bound is this far below the sample's largest log-density:
#: its responsibility is then below ``R_MIN``.
_SKIP_MARGIN = float(-np.log(R_MIN))


class _Tangents(NamedTuple):
    """Tangent coordinates ``u`` (K, N, d) at the current means where ``known`` (K, N)."""

    u: NDArray[np.float64]
    known: NDArray[np.bool_]


def _padded_pairs(active: NDArray[np.bool_]) -> tuple[NDArray[np.intp], NDArray[np.bool_]]:
    """Each row's ``True`` columns, padded to the longest row: indices (K, P) and validity.

    A row's padding repeats its first index (a real sample, weighted zero), so the
    padded pairs can be decomposed with the others.
    """
    count = active.sum(axis=1)
    width = max(int(count.max()), 1)
    order = np.argsort(~active, axis=1, kind="stable")[:, :width]
    valid = np.arange(width) < count[:, None]
    return np.where(valid, order, order[:, :1]), valid


def _logs_at(
    inv_root: NDArray[np.float64], X: NDArray[np.float64], root_x: NDArray[np.float64]
) -> NDArray[np.float64]:
    """``vec logm(M^{-1/2} X M^{-1/2})`` of paired ``inv_root`` :math:`M^{-1/2}` and ``X``."""
    (logs,) = whitened_apply(inv_root, None, X, (np.log,), "X", point_factor=root_x)
    return vec(logs)


def _m_step_pairs(
    t: NDArray[np.float64],
    X: NDArray[np.float64],
    log_x: NDArray[np.float64],
    root_x: NDArray[np.float64],
    resp: NDArray[np.float64],
    *,
    reg: float,
    mean_max_iter: int,
    mean_tol: float,
    previous: tuple[GMMParams, _Tangents] | None,
) -> tuple[GMMParams, _Tangents]:
    r""":func:`m_step` on the pairs of responsibility above :data:`R_MIN`, for m >= 3.

    The same priors, Fréchet means (the Gauss-Newton iteration of
    :func:`spd_envs.manifold.frechet_mean`, from the weighted Log-Euclidean mean
    without ``previous``, from the previous means with it, as
    :func:`_warm_frechet_means`), covariances and safeguard, with every sum over
    the samples of component ``k`` restricted to the samples :math:`n` with
    :math:`r_{nk} >` ``R_MIN``: a left-out sample changes :math:`N_k`, the
    Fréchet gradient and the scatter by a relative :math:`r_{nk} \|u_{kn}\|^2 /
    N_k`, below round-off; the (whitened) logarithms, one eigendecomposition
    each, are computed for those pairs only (a time-based mixture gives each
    sample weight in a few components). ``log_x`` and ``root_x`` are
    :math:`\mathrm{logm}` and :math:`X^{1/2}` of the samples; ``previous`` holds
    the previous parameters and tangent coordinates (known at every pair of
    positive responsibility, :func:`_e_step_pairs`).
    """
    n, m = t.size, X.shape[-1]
    resp, nk, kept = _drop_empty(resp)
    weights = resp.T / nk[:, None]
    means_t = weights @ t
    idx, valid = _padded_pairs(resp.T > R_MIN)
    rows = np.arange(idx.shape[0])[:, None]
    w = np.where(valid, weights[rows, idx], 0.0)
    x_pairs, root_pairs = X[idx], root_x[idx]

    def terms(k, factor, log_det):
        # frechet_descent hands over the rows of its ``w`` of the components still
        # iterating: given the component indices as ``w``, they select their samples
        inv_f = np.linalg.inv(factor)[:, None]
        (logs,) = whitened_apply(inv_f, None, x_pairs[k], (np.log,), "X",
                                 point_factor=root_pairs[k])
        step = np.einsum("kn,knij->kij", w[k], logs)
        cost = np.einsum("kn,knij,knij->k", w[k], logs, logs)
        return step, cost, logs

    components = np.arange(idx.shape[0])
    if previous is None:
        total = w.sum(axis=1, keepdims=True)
        mean_log = np.einsum("kn,knij->kij", w / total, log_x[idx])
        factor = apply(0.5 * mean_log, np.exp, positive=False)
        log_det = 0.5 * np.trace(mean_log, axis1=-2, axis2=-1)
        step, cost, logs = terms(components, factor, log_det)
    else:
        old, old_tangents = previous
        u_start = old_tangents.u[kept][rows, idx]
        start = old.means_X[kept]
        factor = apply(start, np.sqrt, name="means_X")
        log_det = 0.5 * np.linalg.slogdet(start)[1]
        logs = mat(u_start[..., 1:], m)
        step = np.einsum("kn,knij->kij", w, logs)
        cost = np.einsum("kn,kn->k", w, np.sum(u_start[..., 1:] ** 2, axis=-1))
    factor, _, _, cost, gnorm, done, _, logs = frechet_descent(
        X, None, components, factor, log_det, step, cost, logs,
        max_iter=mean_max_iter, tol=mean_tol, terms=terms,
    )
    if previous is None:
        _refuse_unconverged(done, gnorm / np.maximum(1.0, np.sqrt(cost)), mean_max_iter,
                            mean_tol)
    means_X = congruence(factor, np.eye(m))
    _, inv_root = sqrt_invsqrt(means_X, "means_X")
    u = np.concatenate([(t[idx] - means_t[:, None])[..., None],
                        vec(congruence((inv_root @ factor)[:, None], logs))], axis=-1)
    scatter = _scatter(w, u)
    covariances = scatter + reg * np.eye(u.shape[-1])
    back = np.zeros(idx.shape[0], dtype=bool)
    if previous is not None:
        u_old = np.zeros((kept.size,) + u.shape[1:])
        u_old[kept] = u_start
        means_t, means_X, covariances, u, back = _safeguard(
            w, reg, (means_t, means_X, covariances, u), scatter, (old, u_old), kept
        )
    dense = np.zeros((idx.shape[0], n, u.shape[-1]))
    known = np.zeros((idx.shape[0], n), dtype=bool)
    fresh = np.flatnonzero(~back)
    pick = valid[fresh]
    k_rows = np.broadcast_to(fresh[:, None], pick.shape)[pick]
    dense[k_rows, idx[fresh][pick]] = u[fresh][pick]
    known[k_rows, idx[fresh][pick]] = True
    if back.any():
        # a component back at its previous mean keeps every coordinate known there
        dense[back] = old_tangents.u[kept][back]
        known[back] = old_tangents.known[kept][back]
    return GMMParams(nk / n, means_t, means_X, covariances), _Tangents(dense, known)


def _log_density_terms(params: GMMParams) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    r""":math:`L_k^{-1}` (:math:`\Sigma_k = L_k L_k^T`) and :math:`\log \pi_k - \tfrac12 (d
    \log 2\pi + \log\det \Sigma_k)`: the log-density of a pair is the latter minus
    :math:`\tfrac12 \|L_k^{-1} u\|^2`."""
    cov = params.covariances
    chol = _cholesky(cov)
    with np.errstate(divide="ignore"):
        log_prior = np.log(params.priors)
    const = log_prior - 0.5 * (cov.shape[-1] * _LOG_2PI
                               + 2.0 * np.log(np.diagonal(chol, axis1=-2, axis2=-1)).sum(axis=-1))
    return np.linalg.inv(chol), const


def _e_step_pairs(
    t: NDArray[np.float64],
    X: NDArray[np.float64],
    root_x: NDArray[np.float64],
    params: GMMParams,
    tangents: _Tangents,
) -> tuple[float, NDArray[np.float64], _Tangents]:
    r""":func:`e_step` without the pairs whose responsibility is below :data:`R_MIN`.

    The Mahalanobis term of :math:`\log \mathcal{N}(u_{kn}; 0, \Sigma_k)` is at
    least its time part, :math:`u^T \Sigma^{-1} u \ge (t_n - \mu_k)^2 /
    \Sigma_{k,tt}` (the Schur complement), so

    .. math:: \log \pi_k + \log \mathcal{N}(u_{kn}; 0, \Sigma_k) \le b_{kn} =
              \log \pi_k - \tfrac12 \big(d \log 2\pi + \log\det\Sigma_k
              + (t_n - \mu_k)^2 / \Sigma_{k,tt}\big)

    without the sample's matrix. The pairs whose tangent coordinates are
    ``tangents.known`` are evaluated first; a pair with :math:`b_{kn}` more than
    ``-log R_MIN`` below the largest of its sample's is skipped (responsibility
    0, its true one being below ``R_MIN``; the log-likelihood changes by a
    relative ``K R_MIN`` at most), the others get their coordinates (one
    eigendecomposition each) and their exact value. Returns the average
    log-likelihood, the responsibilities (N, K) and the updated tangents.
    """
    cov = params.covariances
    inv_chol, const = _log_density_terms(params)
    bound = const[:, None] - 0.5 * (t[None, :] - params.means_t[:, None]) ** 2 / cov[:, :1, 0]
    u, known = tangents.u.copy(), tangents.known.copy()
    exact = np.full(known.shape, -np.inf)

    def evaluate(pairs: NDArray[np.bool_]) -> None:
        k, i = np.nonzero(pairs)
        z = np.einsum("pij,pj->pi", inv_chol[k], u[k, i])
        exact[k, i] = const[k] - 0.5 * np.einsum("pi,pi->p", z, z)

    evaluate(known)
    need = ~known & (bound > exact.max(axis=0) - _SKIP_MARGIN)
    if need.any():
        k, i = np.nonzero(need)
        _, inv_root = sqrt_invsqrt(params.means_X, "means_X")
        u[k, i, 0] = t[i] - params.means_t[k]
        u[k, i, 1:] = _logs_at(inv_root[k], X[i], root_x[i])
        known |= need
        evaluate(need)
    log_prob, resp = _normalized(exact.T)
    return float(log_prob.mean()), resp, _Tangents(u, known)


# ---------------------------------------------------------------------------
# EM on time windows (2x2)
# ---------------------------------------------------------------------------


#: From this many samples on, :func:`fit_gmm` runs the windowed steps on 2x2 samples;
#: below, the plain ones are faster (their fewer numpy calls outweigh the pairs
#: left out: about 600 samples at 10 states on R-LASA shapes).
_WINDOWED_MIN_SAMPLES = 800


class _Sorted2x2(NamedTuple):
    """2x2 samples in time order and what the windowed EM computes of them once per fit.

    ``t`` (N,) sorted times, ``x_vec`` (3, N) the Mandel vectors as columns,
    ``log_det`` (N,) :math:`\\log\\det X` (:func:`spd2.det`), ``log_x`` (N, 4)
    the entries of :math:`\\mathrm{logm} X` (the Log-Euclidean start of the Fréchet means).
    """

    t: NDArray[np.float64]
    x_vec: NDArray[np.float64]
    log_det: NDArray[np.float64]
    log_x: NDArray[np.float64]


def _sorted_2x2(t: NDArray[np.float64], X: NDArray[np.float64]) -> _Sorted2x2:
    """The :class:`_Sorted2x2` of samples already in time order."""
    mantissa, exponent = spd2.det(X)
    return _Sorted2x2(t, np.ascontiguousarray(vec(X).T), np.log(mantissa) + exponent * _LOG_2,
                      apply(X, np.log, name="X").reshape(-1, 4))


class _Windows(NamedTuple):
    """Tangent coordinates on one window of the time-sorted samples per component.

    Component ``k`` has the samples ``lo[k] <= n < hi[k]`` and ``u[k]``, shape
    (d, hi[k] - lo[k]), their tangent coordinates at its mean :math:`M_k` (time,
    then the whitened Mandel coordinates); ``whiten`` (K, 3, 3) is the Mandel
    congruence matrix of :math:`M_k^{-1/2}` and ``log_det`` (K,) :math:`\\log\\det
    M_k`. After an E-step, ``reach_lo[k] <= n < reach_hi[k]`` is the span of the
    samples its time bound could not skip (empty: equal bounds).
    """

    lo: NDArray[np.intp]
    hi: NDArray[np.intp]
    u: list[NDArray[np.float64]]
    whiten: NDArray[np.float64]
    log_det: NDArray[np.float64]
    reach_lo: NDArray[np.intp] | None = None
    reach_hi: NDArray[np.intp] | None = None


def _whitened_logs(
    samples: _Sorted2x2, spans: list, whiten: NDArray[np.float64], log_det: NDArray[np.float64]
) -> list[NDArray[np.float64]]:
    """``vec logm(M_k^{-1/2} X_n M_k^{-1/2})`` (3, b - a) of each span ``(k, a, b)``,
    from the ``whiten`` and ``log_det`` of :class:`_Windows` (one :func:`spd2.log_mandel`)."""
    if not spans:
        return []
    rows = np.concatenate([whiten[k] @ samples.x_vec[:, a:b] for k, a, b in spans], axis=1)
    lengths = [b - a for _, a, b in spans]
    log_det_x = np.concatenate([samples.log_det[a:b] for _, a, b in spans])
    log_det_x -= np.repeat(log_det[[k for k, _, _ in spans]], lengths)
    logs = spd2.log_mandel(rows, log_det_x)
    at = np.cumsum([0] + lengths)
    return [logs[:, i:j] for i, j in zip(at[:-1], at[1:])]


def _m_step_windows(
    samples: _Sorted2x2,
    resp: NDArray[np.float64],
    *,
    reg: float,
    mean_max_iter: int,
    mean_tol: float,
    previous: tuple[GMMParams, _Windows] | None,
) -> tuple[GMMParams, _Windows]:
    r""":func:`m_step` of 2x2 samples on a window of responsibilities above :data:`R_MIN`.

    Component ``k``'s sums over the samples run over the time-sorted samples
    from the first to the last of responsibility above ``R_MIN`` (a window that
    holds every pair :func:`_m_step_pairs` keeps, and some of its left-out
    ones), else the same steps as :func:`m_step`: priors, the Fréchet means of
    :func:`_frechet_means_2x2` (from the weighted Log-Euclidean mean, the same
    line-searched Gauss-Newton iteration on Mandel vectors), covariances and the
    safeguard. Each window is a slice of the samples: the logarithms of a
    component are one (3, 3) matrix product of a slice and the closed form of
    :func:`spd2.log_mandel` (one call for all components), without gathers.
    The tangent coordinates at the new means also cover the samples the
    previous E-step could not skip (its ``reach``), so that the next E-step
    rarely has to compute any. The rotation :math:`Q = M^{-1/2} F` of the
    final factor :math:`F = M^{1/2} Q` is its polar factor
    (:func:`spd2.polar_rotation`). ``previous`` holds the previous parameters
    and their windows (:func:`_e_step_windows`, which cover every pair of
    positive responsibility).
    """
    t = samples.t
    n = t.size
    resp, nk, kept = _drop_empty(resp)
    weights = resp.T / nk[:, None]
    means_t = weights @ t
    active = resp.T > R_MIN
    lo = active.argmax(axis=1)
    hi = n - active[:, ::-1].argmax(axis=1)
    counts = hi - lo
    start = np.concatenate([[0], np.cumsum(counts)])
    cols = [slice(a, b) for a, b in zip(lo, hi)]
    # the normalized weights and Log-Euclidean start of _frechet_means_2x2
    w = weights / weights.sum(axis=-1, keepdims=True)
    w_flat = np.concatenate([w[k, c] for k, c in enumerate(cols)])
    mean_log = (w @ samples.log_x).reshape(-1, 2, 2)
    factor = apply(0.5 * mean_log, np.exp, positive=False)
    log_det = 0.5 * np.trace(mean_log, axis1=-2, axis2=-1)
    log_det_flat = np.concatenate([samples.log_det[c] for c in cols])

    def terms(ks, factor, log_det):
        # frechet_descent hands over the rows of its ``w`` of the components still
        # iterating: given the component indices as ``w``, they select their windows
        cong = spd2.congruence_matrix(np.linalg.inv(factor))
        rows = np.concatenate([c @ samples.x_vec[:, cols[k]] for c, k in zip(cong, ks)], axis=1)
        if ks.size == lo.size:
            at, w_at, log_det_x = start, w_flat, log_det_flat
        else:
            pick = np.concatenate([np.arange(start[k], start[k + 1]) for k in ks])
            at = np.concatenate([[0], np.cumsum(counts[ks])])
            w_at, log_det_x = w_flat[pick], log_det_flat[pick]
        log_det_x = log_det_x - np.repeat(2.0 * log_det, counts[ks])
        logs = spd2.log_mandel(rows, log_det_x)
        squares = np.einsum("in,in->n", logs, logs, out=log_det_x)
        squares *= w_at
        cost = np.add.reduceat(squares, at[:-1])
        blocks = np.empty(ks.size, dtype=object)  # frechet_descent keeps them by component
        step = np.empty((ks.size, 3))
        for j, (a, b) in enumerate(zip(at[:-1], at[1:])):
            blocks[j] = logs[:, a:b]
            step[j] = blocks[j] @ w_at[a:b]
        return mat(step, 2), cost, blocks

    components = np.arange(lo.size)
    step, cost, logs = terms(components, factor, log_det)
    factor, log_det, _, cost, gnorm, done, _, logs = frechet_descent(
        None, None, components, factor, log_det, step, cost, logs,
        max_iter=mean_max_iter, tol=mean_tol, terms=terms,
    )
    if previous is None:
        _refuse_unconverged(done, gnorm / np.maximum(1.0, np.sqrt(cost)), mean_max_iter,
                            mean_tol)
    means_X = congruence(factor, np.eye(2))
    rotation = spd2.polar_rotation(factor)
    to_mean = spd2.congruence_matrix(rotation)
    whiten = to_mean @ spd2.congruence_matrix(np.linalg.inv(factor))
    log_det_mean = 2.0 * log_det
    # the windows of the tangent coordinates: the previous E-step's reach too
    out_lo, out_hi = lo, hi
    if previous is not None and previous[1].reach_lo is not None:
        reach_lo, reach_hi = previous[1].reach_lo[kept], previous[1].reach_hi[kept]
        reached = reach_hi > reach_lo
        out_lo = np.where(reached, np.minimum(lo, reach_lo), lo)
        out_hi = np.where(reached, np.maximum(hi, reach_hi), hi)
    spans = [(k, a, b) for k in components
             for a, b in ((out_lo[k], lo[k]), (hi[k], out_hi[k])) if b > a]
    extra = iter(_whitened_logs(samples, spans, whiten, log_det_mean))
    u, inner = [], []
    for k in components:
        u.append(np.empty((4, out_hi[k] - out_lo[k])))
        np.subtract(t[out_lo[k]:out_hi[k]], means_t[k], out=u[k][0])
        a, b = lo[k] - out_lo[k], hi[k] - out_lo[k]
        np.matmul(to_mean[k], logs[k], out=u[k][1:, a:b])
        if a > 0:
            u[k][1:, :a] = next(extra)
        if b < u[k].shape[1]:
            u[k][1:, b:] = next(extra)
        inner.append(u[k][:, a:b])
    # the scatter of m_step: its weights, not those renormalized for the Fréchet mean
    weights_at = [weights[k, c] for k, c in enumerate(cols)]
    scatter = np.stack([(b * wk) @ b.T for b, wk in zip(inner, weights_at)])
    covariances = scatter + reg * np.eye(4)
    windows = _Windows(out_lo, out_hi, u, whiten, log_det_mean)
    if previous is not None:
        old, old_windows = previous
        old_k = np.flatnonzero(kept)
        # a window of positive responsibility lies in the previous one
        u_old = [old_windows.u[j][:, a - old_windows.lo[j]:b - old_windows.lo[j]]
                 for j, a, b in zip(old_k, lo, hi)]
        scatter_old = np.stack([(b * wk) @ b.T for b, wk in zip(u_old, weights_at)])
        covariances, back = _safeguard_choice(reg, scatter, scatter_old, covariances,
                                              old.covariances[kept])
        if back.any():
            # a component back at its previous mean keeps every coordinate known there
            means_t = np.where(back, old.means_t[kept], means_t)
            means_X = np.where(back[:, None, None], old.means_X[kept], means_X)
            windows = _Windows(
                np.where(back, old_windows.lo[old_k], out_lo),
                np.where(back, old_windows.hi[old_k], out_hi),
                [old_windows.u[j] if b else uk for j, b, uk in zip(old_k, back, u)],
                np.where(back[:, None, None], old_windows.whiten[old_k], whiten),
                np.where(back, old_windows.log_det[old_k], log_det_mean))
    return GMMParams(nk / n, means_t, means_X, covariances), windows


def _normalized_windows(
    log_w: NDArray[np.float64], lo: NDArray[np.intp], hi: NDArray[np.intp]
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """:func:`_normalized` of ``log_w.T`` for ``log_w`` (K, N) of ``-inf`` outside each row's
    window ``lo[k]:hi[k]``: the same arithmetic, the exponential of the windows only
    (``exp(-inf)`` takes numpy's slow path)."""
    top = log_w.max(axis=0)
    top[np.isneginf(top)] = 0.0
    shifted = np.zeros(log_w.shape)
    for k, (a, b) in enumerate(zip(lo, hi)):
        window = shifted[k, a:b]
        np.subtract(log_w[k, a:b], top[a:b], out=window)
        np.exp(window, out=window)
    total = shifted.sum(axis=0)
    with np.errstate(divide="ignore"):
        log_total = np.log(total) + top
    shifted /= total
    return log_total, shifted.T


def _e_step_windows(
    samples: _Sorted2x2, params: GMMParams, windows: _Windows
) -> tuple[float, NDArray[np.float64], _Windows]:
    r""":func:`_e_step_pairs` of 2x2 samples on windows of the time-sorted samples.

    The pairs of the windows are evaluated first; a window then grows to cover
    every sample whose time bound :math:`b_{kn}` is within ``-log R_MIN`` of the
    sample's largest log-density (the pairs :func:`_e_step_pairs` would
    evaluate, and the samples between them; their span is the windows'
    ``reach``), its new samples getting their coordinates at the mean
    (:func:`_whitened_logs`) and their exact value. Returns the average
    log-likelihood, the responsibilities (N, K, zero outside the windows) and
    the grown windows.
    """
    t = samples.t
    cov = params.covariances
    k_count = cov.shape[0]
    inv_chol, const = _log_density_terms(params)
    exact = np.full((k_count, t.size), -np.inf)

    def evaluate(k: int, lo: int, hi: int, u: NDArray[np.float64]) -> None:
        z = inv_chol[k] @ u
        exact[k, lo:hi] = const[k] - 0.5 * np.einsum("in,in->n", z, z)

    lo, hi = windows.lo, windows.hi
    for k in range(k_count):
        evaluate(k, lo[k], hi[k], windows.u[k])
    bound = t[None, :] - params.means_t[:, None]
    bound *= bound
    bound *= -0.5 / cov[:, :1, 0]
    bound += const[:, None]
    need = bound > exact.max(axis=0) - _SKIP_MARGIN
    some = need.any(axis=1)
    reach_lo = np.where(some, need.argmax(axis=1), 0)
    reach_hi = np.where(some, t.size - need[:, ::-1].argmax(axis=1), 0)
    new_lo = np.where(some, np.minimum(lo, reach_lo), lo)
    new_hi = np.where(some, np.maximum(hi, reach_hi), hi)
    spans = [(k, a, b) for k in range(k_count)
             for a, b in ((new_lo[k], lo[k]), (hi[k], new_hi[k])) if b > a]
    u = list(windows.u)
    for (k, a, b), logs in zip(spans, _whitened_logs(samples, spans, windows.whiten,
                                                      windows.log_det)):
        piece = np.empty((4, b - a))
        np.subtract(t[a:b], params.means_t[k], out=piece[0])
        piece[1:] = logs
        evaluate(k, a, b, piece)
        u[k] = np.concatenate([piece, u[k]] if b <= lo[k] else [u[k], piece], axis=1)
    log_prob, resp = _normalized_windows(exact, new_lo, new_hi)
    return float(log_prob.mean()), resp, windows._replace(
        lo=new_lo, hi=new_hi, u=u, reach_lo=reach_lo, reach_hi=reach_hi)


# ---------------------------------------------------------------------------
# Initialization and EM
# ---------------------------------------------------------------------------


def init_responsibilities(
    t: NDArray[np.float64],
    X: NDArray[np.float64],
    n_states: int,
    init: str = "time",
    random_state: int | None = None,
) -> NDArray[np.float64]:
    """Hard initial responsibilities, shape ``(N, n_states)``.

    ``"time"``: the time range is cut into ``n_states`` equal bins (the
    customary initialization of time-indexed skills, Calinon's
    ``init_GMM_timeBased``). ``"kmeans"``: :class:`sklearn.cluster.KMeans`
    (k-means++, ``n_init=1``, seeded by ``random_state``) on the Log-Euclidean
    features ``(t, vec logm X)``, each column scaled to unit variance so that
    time and matrix weigh alike.
    """
    n = t.size
    if init == "time":
        span = t.max() - t.min()
        rel = (t - t.min()) / span if span > 0 else np.zeros(n)
        labels = np.minimum((rel * n_states).astype(np.intp), n_states - 1)
    elif init == "kmeans":
        from sklearn.cluster import KMeans

        features = np.column_stack([t, vec(apply(X, np.log, name="X"))])
        scale = features.std(axis=0)
        features = features / np.where(scale > 0, scale, 1.0)
        labels = KMeans(n_clusters=n_states, n_init=1, random_state=random_state).fit_predict(
            features
        )
    else:
        raise ValueError(f"init must be 'time' or 'kmeans'; found {init!r}")
    resp = np.zeros((n, n_states))
    resp[np.arange(n), labels] = 1.0
    return resp


def fit_gmm(
    t: ArrayLike,
    X: ArrayLike,
    n_states: int,
    *,
    max_iter: int = 100,
    tol: float = 1e-6,
    reg: float = 1e-6,
    init: str = "time",
    random_state: int | None = None,
    mean_max_iter: int = 100,
    mean_tol: float = 1e-9,
) -> GMMFit:
    """Expectation-maximization for the mixture on :math:`\\mathbb{R} \\times \\mathcal{S}_{++}^m`.

    After the initial M-step (on :func:`init_responsibilities`), each
    iteration runs :func:`m_step` (with its generalized-EM safeguard, so the
    log-likelihood never decreases) then :func:`e_step`, until the average
    log-likelihood changes by less than ``tol`` or ``max_iter`` iterations
    have run (as :class:`sklearn.mixture.GaussianMixture`). The steps run on
    the (component, sample) pairs of responsibility above :data:`R_MIN`: for
    ``m >= 3`` those pairs (:func:`_m_step_pairs`, :func:`_e_step_pairs`), for
    2x2 samples one window of the time-sorted samples per component, from its
    first to its last such pair (:func:`_m_step_windows`,
    :func:`_e_step_windows`; from 800 samples on, below which :func:`m_step`
    and :func:`e_step` on every pair are faster). It is the same iteration to
    round-off, with a logarithm for a fraction of the pairs (those of a
    time-based mixture lie in a few components each).

    Parameters
    ----------
    t : array_like, shape (N,)
        Sample times (pooled over demonstrations).
    X : array_like, shape (N, m, m)
        SPD samples.
    n_states : int
        Number of components, ``1 <= n_states <= N``.
    max_iter, tol
        EM stopping rule.
    reg : float
        Diagonal loading of the covariances (see :func:`m_step`), >= 0.
    init : {"time", "kmeans"}
        See :func:`init_responsibilities`.
    random_state : int, optional
        Seed of the k-means initialization.
    mean_max_iter, mean_tol
        Gauss-Newton settings of the Fréchet means.

    Returns
    -------
    GMMFit

    Raises
    ------
    ValueError
        On bad data or hyper-parameters, ``n_states > N``, or a covariance that
        is not positive definite (increase ``reg``).

    Warns
    -----
    EmptyComponentWarning
        When a component is dropped.
    sklearn.exceptions.ConvergenceWarning
        When EM stops at ``max_iter`` (scikit-learn's class, as GaussianMixture).
    """
    t, X = _check_data(t, X)
    n_states = positive_int(n_states, "n_states")
    if n_states > t.size:
        raise ValueError(
            f"n_states must be <= the number of samples N = {t.size}; found {n_states} "
            "(use fewer states or more samples)"
        )
    max_iter = positive_int(max_iter, "max_iter")
    tol = positive_float(tol, "tol")
    reg = positive_float(reg, "reg", allow_zero=True)
    mean_max_iter = positive_int(mean_max_iter, "mean_max_iter")
    mean_tol = positive_float(mean_tol, "mean_tol")
    if random_state is not None and (
        isinstance(random_state, bool) or not isinstance(random_state, (int, np.integer))
    ):
        raise ValueError(f"random_state must be None or an int seed; found {random_state!r}")

    resp = init_responsibilities(t, X, n_states, init, random_state)
    settings = dict(reg=reg, mean_max_iter=mean_max_iter, mean_tol=mean_tol)
    if X.shape[-1] == 2 and t.size < _WINDOWED_MIN_SAMPLES:
        def m_and_e(resp, previous):
            params, _, u = m_step(t, X, resp, previous=previous, **settings)
            loglik, resp, _ = e_step(t, X, params, u)
            return params, u, loglik, resp
    elif X.shape[-1] == 2:
        order = np.argsort(t, kind="stable")
        samples = _sorted_2x2(t[order], X[order])
        resp = resp[order]

        def m_and_e(resp, previous):
            params, windows = _m_step_windows(samples, resp, previous=previous, **settings)
            loglik, resp, windows = _e_step_windows(samples, params, windows)
            return params, windows, loglik, resp
    else:
        log_x, root_x = apply_many(X, (np.log, np.sqrt), name="X")

        def m_and_e(resp, previous):
            params, tangents = _m_step_pairs(t, X, log_x, root_x, resp, previous=previous,
                                             **settings)
            loglik, resp, tangents = _e_step_pairs(t, X, root_x, params, tangents)
            return params, tangents, loglik, resp

    params, u, loglik, resp = m_and_e(resp, None)
    history = [loglik]
    converged = False
    n_iter = 0
    for n_iter in range(1, max_iter + 1):
        params, u, loglik, resp = m_and_e(resp, (params, u))
        history.append(loglik)
        if abs(history[-1] - history[-2]) < tol:
            converged = True
            break
    if not converged:
        from sklearn.exceptions import ConvergenceWarning as SkConvergenceWarning

        warnings.warn(
            f"EM did not converge: the average log-likelihood still changed by "
            f"{abs(history[-1] - history[-2]):.3g} >= tol={tol:g} after max_iter={max_iter} "
            "iterations; increase max_iter or tol",
            SkConvergenceWarning,
            stacklevel=2,
        )
    return GMMFit(params, np.asarray(history), n_iter, converged)


# ---------------------------------------------------------------------------
# Regression
# ---------------------------------------------------------------------------


def time_responsibilities(t: NDArray[np.float64], params: GMMParams) -> NDArray[np.float64]:
    """Responsibilities of the components for query times, shape ``(T, K)``.

    .. math:: h_k(t) = \\frac{\\pi_k \\mathcal{N}(t; \\mu_k, \\Sigma_{k,tt})}
              {\\sum_j \\pi_j \\mathcal{N}(t; \\mu_j, \\Sigma_{j,tt})}

    computed in log space, so that no time, however far from the data, gets
    all-zero weights.
    """
    var = params.covariances[:, 0, 0]
    with np.errstate(divide="ignore"):
        log_h = (
            np.log(params.priors)
            - 0.5 * (_LOG_2PI + np.log(var))
            - 0.5 * (t[:, None] - params.means_t) ** 2 / var
        )
    return _normalized(log_h)[1]


def _neg_xlogx(w: NDArray[np.float64]) -> NDArray[np.float64]:
    return -w * np.log(w)


def _tangent_step(
    Q: NDArray[np.float64],
    h: NDArray[np.float64],
    c: NDArray[np.float64],
    roots: NDArray[np.float64],
    inv_roots: NDArray[np.float64],
    slopes: NDArray[np.float64],
) -> NDArray[np.float64]:
    """:math:`\\sum_k h_k\\, u_k` as a (plain) tangent vector at ``Q``, shape (T, m, m).

    With :math:`P_k = M_k^{-1/2} Q M_k^{-1/2}` and the transport
    :math:`B_{M \\to Q}(V) = C V C^T`, :math:`C = M^{1/2} P^{1/2} M^{-1/2}`,

    .. math:: u_k = B_{M_k \\to Q}\\big(-\\mathrm{Log}_{M_k} Q + c_k B_k\\big)
              = M_k^{1/2} \\big(-P_k \\mathrm{logm} P_k + c_k P_k^{1/2} W_k
              P_k^{1/2}\\big) M_k^{1/2},

    since :math:`\\mathrm{Log}_Q M = -B_{M \\to Q}(\\mathrm{Log}_M Q)` and
    ``W_k`` is the whitened slope :math:`M_k^{-1/2} B_k M_k^{-1/2}`.

    Only the pairs (time, component) with :math:`h_k(t) > 10^{-16}` are
    evaluated: the others change the sum by less than the round-off of its
    largest term (every time has a component with :math:`h_k \\geq 1/K`).
    """
    ti, ki = np.nonzero(h > _H_MIN)
    P = congruence(inv_roots[ki], Q[ti])
    towards, sqrt_p = apply_many(P, (_neg_xlogx, np.sqrt), positive=False)
    slope = congruence(sqrt_p, slopes[ki])
    inner = towards + c[ti, ki][:, None, None] * slope
    terms = h[ti, ki][:, None, None] * congruence(roots[ki], inner)
    starts = np.flatnonzero(np.r_[True, ti[1:] != ti[:-1]])
    return np.add.reduceat(terms, starts, axis=0)


def _gmr_iterations_2x2(
    Q: NDArray[np.float64],
    h: NDArray[np.float64],
    c: NDArray[np.float64],
    roots: NDArray[np.float64],
    inv_roots: NDArray[np.float64],
    slopes: NDArray[np.float64],
    n_iter: NDArray[np.intp],
    max_iter: int,
    tol: float,
) -> tuple[NDArray[np.float64], NDArray[np.intp]]:
    r"""The iterations of :func:`gmr` for 2x2 matrices, in Pauli coordinates.

    The same steps as the general loop (:func:`_tangent_step`, then
    :math:`\hat X \leftarrow \hat X^{1/2} \mathrm{expm}(\hat X^{-1/2} \Delta
    \hat X^{-1/2}) \hat X^{1/2}`), every matrix as its three coordinates
    (:func:`spd2.pauli_congruence`, :func:`spd2.pauli_functions`): contiguous arrays
    and a fraction of the array operations of the matrix kernels. ``n_iter``
    is updated in place; returns the estimates and the times still active.
    """
    q = tuple(np.ascontiguousarray(a) for a in spd2.pauli(Q).T)
    roots_p, inv_p, slopes_p = (spd2.pauli(x).T for x in (roots, inv_roots, slopes))
    # the (time, component) pairs of _tangent_step, with their constants
    pair_t, pair_k = np.nonzero(h > _H_MIN)
    pairs = (h[pair_t, pair_k], c[pair_t, pair_k], *spd2.pauli_congruence_factors(inv_p[:, pair_k]),
             *slopes_p[:, pair_k], *spd2.pauli_congruence_factors(roots_p[:, pair_k]))
    alive = np.ones(Q.shape[0], dtype=bool)
    active = np.arange(Q.shape[0])
    for _ in range(max_iter):
        if active.size == 0:
            break
        if active.size == Q.shape[0]:
            ti, (weight, rate, *per_pair) = pair_t, pairs
        else:
            keep = alive[pair_t]
            ti, (weight, rate, *per_pair) = pair_t[keep], (a[keep] for a in pairs)
        P = spd2.pauli_congruence_by(per_pair[:5], tuple(a[ti] for a in q))
        towards, sqrt_p = spd2.pauli_functions(P, (_neg_xlogx, np.sqrt))
        slope = spd2.pauli_congruence(sqrt_p, per_pair[5:8])
        inner = tuple(u + rate * v for u, v in zip(towards, slope))
        terms = spd2.pauli_congruence_by(per_pair[8:], inner)
        starts = np.flatnonzero(np.r_[True, ti[1:] != ti[:-1]])
        delta = tuple(np.add.reduceat(weight * a, starts) for a in terms)
        qa = tuple(a[active] for a in q)
        root_q, inv_root_q = spd2.pauli_functions(qa, (np.sqrt, inv_sqrt))
        step = spd2.pauli_congruence(inv_root_q, delta)
        (expm,) = spd2.pauli_functions(step, (np.exp,), positive=False)
        new = spd2.pauli_congruence(root_q, expm)
        for a, b in zip(q, new):
            a[active] = b
        n_iter[active] += 1
        norm = np.sqrt(2.0 * (step[0] * step[0] + step[1] * step[1] + step[2] * step[2]))
        alive[active[norm < tol]] = False
        active = active[norm >= tol]
    return spd2.from_pauli(np.stack(q, axis=-1)), active


def gmr(
    t: ArrayLike,
    params: GMMParams,
    *,
    max_iter: int = 50,
    tol: float = 1e-8,
    return_cov: bool = False,
) -> tuple[NDArray[np.float64], NDArray[np.float64] | None, NDArray[np.intp]]:
    """Gaussian mixture regression of the SPD output on the time input.

    Iterative conditioning on the manifold (Jaquier & Calinon 2017): from
    :math:`\\hat X_0 = M_{\\arg\\max_k h_k(t)}`, repeat

    .. math:: \\Delta = \\sum_k h_k(t) \\big(\\mathrm{Log}_{\\hat X} M_k
              + B_{M_k \\to \\hat X}(\\Sigma_{k,Xt}) \\Sigma_{k,tt}^{-1}
              (t - \\mu_k)\\big), \\qquad \\hat X \\leftarrow
              \\mathrm{Exp}_{\\hat X}(\\Delta)

    until the affine-invariant norm of :math:`\\Delta` is below ``tol``
    (each query time stops on its own, so a batch gives the same result as
    one time at a time). The conditional covariance, in whitened Mandel
    coordinates at :math:`\\hat X` (``vec`` of :math:`\\hat X^{-1/2} V \\hat
    X^{-1/2}`), is the law of total covariance

    .. math:: \\hat\\Sigma = \\sum_k h_k \\big(L_k (\\Sigma_{k,XX}
              - \\Sigma_{k,Xt} \\Sigma_{k,tt}^{-1} \\Sigma_{k,tX}) L_k^T
              + u_k u_k^T\\big) - \\Delta \\Delta^T,

    where :math:`L_k` = :func:`congruence_matrix` of the orthogonal
    :math:`R_k = \\hat X^{-1/2} M_k^{1/2} P_k^{1/2}` is the transport in
    whitened coordinates and :math:`u_k` the bracket above (pbdlib's
    ``rgmr_regressor`` omits the spread term :math:`u_k u_k^T - \\Delta\\Delta^T`).

    Outside the training range the responsibilities (in log space, so never
    all zero) go to the boundary component and, far away, to the one of widest
    time variance; the mean then follows that component's regression line,
    :math:`\\mathrm{Exp}_{M_k}(B_k (t - \\mu_k))`, i.e. it keeps moving along a
    geodesic at the component's average rate rather than holding the last value.

    Parameters
    ----------
    t : array_like, shape (T,)
        Query times (any finite values).
    params : GMMParams
    max_iter : int
        Largest number of iterations.
    tol : float
        Tolerance on the Riemannian norm of the step.
    return_cov : bool
        Also compute the conditional covariances.

    Returns
    -------
    mean : ndarray, shape (T, m, m)
    cov : ndarray, shape (T, n, n) or None
    n_iter : ndarray of int, shape (T,)
        Iterations used at each time.

    Warns
    -----
    spd_envs.manifold.ConvergenceWarning
        If some time did not reach ``tol`` in ``max_iter`` iterations.
    """
    t = np.asarray(t, dtype=np.float64)
    if t.ndim != 1 or not np.all(np.isfinite(t)):
        raise ValueError(f"t must be a finite array of shape (T,); found shape {t.shape}")
    max_iter = positive_int(max_iter, "max_iter")
    tol = positive_float(tol, "tol")
    m = params.means_X.shape[-1]
    h = time_responsibilities(t, params)
    c = t[:, None] - params.means_t
    slopes = mat(params.covariances[:, 1:, 0] / params.covariances[:, :1, 0], m)
    roots, inv_roots = sqrt_invsqrt(params.means_X, "means_X")
    Q = params.means_X[np.argmax(h, axis=1)].copy()
    n_iter = np.zeros(t.size, dtype=np.intp)
    active = np.arange(t.size)
    if m == 2:
        Q, active = _gmr_iterations_2x2(Q, h, c, roots, inv_roots, slopes, n_iter, max_iter, tol)
    for _ in range(max_iter if m != 2 else 0):
        if active.size == 0:
            break
        Qa = Q[active]
        delta = _tangent_step(Qa, h[active], c[active], roots, inv_roots, slopes)
        root_q, inv_root_q = apply_many(Qa, (np.sqrt, inv_sqrt), positive=False)
        step = congruence(inv_root_q, delta)
        Q[active] = congruence(root_q, apply_many(step, (np.exp,), positive=False)[0])
        n_iter[active] += 1
        active = active[np.sqrt(np.sum(step * step, axis=(-2, -1))) >= tol]
    if active.size:
        warnings.warn(
            f"GMR did not reach tol={tol:g} in max_iter={max_iter} iterations at "
            f"{active.size} of {t.size} times; increase gmr_max_iter or gmr_tol",
            ConvergenceWarning,
            stacklevel=2,
        )
    if not np.all(np.isfinite(Q)):
        raise ValueError(
            "GMR produced non-finite matrices: the query times are too far outside the "
            "training range for the regression lines; query closer to the data"
        )
    return Q, (_conditional_cov(Q, h, c, params, roots, inv_roots) if return_cov else None), n_iter


def _conditional_cov(
    Q: NDArray[np.float64],
    h: NDArray[np.float64],
    c: NDArray[np.float64],
    params: GMMParams,
    roots: NDArray[np.float64],
    inv_roots: NDArray[np.float64],
) -> NDArray[np.float64]:
    """Conditional covariance in whitened coordinates at ``Q`` (see :func:`gmr`)."""
    cov = params.covariances
    root_q, inv_root_q = sqrt_invsqrt(Q, "estimate")
    P = congruence(inv_roots, Q[:, None])
    sqrt_p, log_p = apply_many(P, (np.sqrt, np.log), positive=False)
    R = inv_root_q[:, None] @ roots @ sqrt_p
    L = congruence_matrix(R)
    m = Q.shape[-1]
    slope = cov[:, 1:, 0] / cov[:, :1, 0]
    inner = -log_p + c[..., None, None] * mat(slope, m)
    u = vec(congruence(R, inner))
    mean_u = np.einsum("tk,tki->ti", h, u)
    schur = cov[:, 1:, 1:] - np.einsum("ki,kj->kij", slope, cov[:, 0, 1:])
    within = np.einsum("tkij,kjl,tkml->tkim", L, schur, L)
    total = np.einsum("tk,tkij->tij", h, within + u[..., :, None] * u[..., None, :])
    total -= mean_u[:, :, None] * mean_u[:, None, :]
    return 0.5 * (total + np.swapaxes(total, -1, -2))
