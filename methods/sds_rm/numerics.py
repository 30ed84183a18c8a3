"""Numerics of SDS-RM: the joint GMM, its regression (GMR), Jacobian and inverse.

The diffeomorphism of SDS-RM maps the tangent space at the goal onto itself.
It is the GMR conditional mean of a Gaussian mixture fitted to joint samples
:math:`(x, y)` (base-system sample, demonstration sample), both ``d``-vectors:

.. math::

    \\phi(x) = \\sum_k h_k(x)\\, m_k(x), \\qquad
    m_k(x) = \\mu^y_k + A_k (x - \\mu^x_k), \\qquad
    A_k = \\Sigma^{yx}_k (\\Sigma^{xx}_k)^{-1},

    h_k(x) = \\frac{\\pi_k \\mathcal{N}(x; \\mu^x_k, \\Sigma^{xx}_k)}
                  {\\sum_j \\pi_j \\mathcal{N}(x; \\mu^x_j, \\Sigma^{xx}_j)},

and its Jacobian, with :math:`b_k = (\\Sigma^{xx}_k)^{-1} (x - \\mu^x_k)` and
:math:`\\bar b = \\sum_k h_k b_k` (since :math:`\\nabla h_k = h_k (\\bar b - b_k)`),

.. math::

    J_\\phi(x) = \\sum_k h_k(x) \\big(A_k + m_k(x) (\\bar b - b_k)^T\\big).

Responsibilities are computed in log space, so points far from the data get
the weights of the nearest component (in Mahalanobis distance) instead of NaN.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

__all__ = ["ConditionalGMM", "em_full", "fit_joint_gmm", "conditional", "invert"]

_LOG_2PI = float(np.log(2.0 * np.pi))


@dataclass(frozen=True)
class ConditionalGMM:
    """Precomputed terms of a GMR from the first ``d`` dimensions to the last ``d``.

    Attributes
    ----------
    log_norm : ndarray, shape (K,)
        :math:`\\log \\pi_k - \\tfrac12 \\log\\det(2\\pi\\Sigma^{xx}_k)`.
    mu_in, mu_out : ndarray, shape (K, d)
    precision_in : ndarray, shape (K, d, d)
        :math:`(\\Sigma^{xx}_k)^{-1}`.
    gain : ndarray, shape (K, d, d)
        :math:`A_k`.
    """

    log_norm: NDArray[np.float64]
    mu_in: NDArray[np.float64]
    mu_out: NDArray[np.float64]
    precision_in: NDArray[np.float64]
    gain: NDArray[np.float64]

    @classmethod
    def from_joint(
        cls,
        priors: NDArray[np.float64],
        means: NDArray[np.float64],
        covariances: NDArray[np.float64],
        *,
        reverse: bool = False,
    ) -> ConditionalGMM:
        """Terms of the GMR of the last ``d`` dimensions given the first ``d``.

        With ``reverse``, the first ``d`` given the last ``d`` (the inverse
        regression, used as the starting guess of :func:`invert`).

        Raises
        ------
        numpy.linalg.LinAlgError
            If an input covariance block is not positive definite.
        """
        d = means.shape[1] // 2
        i, o = (slice(d, None), slice(None, d)) if reverse else (slice(None, d), slice(d, None))
        s_in = covariances[:, i, i]
        chol = np.linalg.cholesky(s_in)
        logdet = 2.0 * np.log(np.diagonal(chol, axis1=1, axis2=2)).sum(axis=1)
        precision = np.linalg.inv(s_in)
        precision = 0.5 * (precision + np.swapaxes(precision, 1, 2))
        gain = covariances[:, o, i] @ precision
        with np.errstate(divide="ignore"):
            log_prior = np.log(priors)
        return cls(
            log_norm=log_prior - 0.5 * (logdet + d * _LOG_2PI),
            mu_in=means[:, i].copy(),
            mu_out=means[:, o].copy(),
            precision_in=precision,
            gain=gain,
        )


def fit_joint_gmm(
    data: NDArray[np.float64],
    n_components: int,
    *,
    pinned: NDArray[np.float64],
    reg_covar: float,
    max_iter: int,
    tol: float,
    random_state: int | None,
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64], int, bool]:
    """EM of a full-covariance GMM on joint samples, one component's mean pinned.

    The algorithm of :class:`sklearn.mixture.GaussianMixture` with ``means_init``
    (``init_params="kmeans"``, ``n_init=1``): the means start from k-means
    (``n_components - 1`` clusters, seeded by ``random_state``) and ``pinned``;
    the initial weights and covariances from the hard labels of a second
    k-means with ``n_components`` clusters, as scikit-learn does. The EM
    iterations (:func:`em_full`) are batched over the components instead of
    scikit-learn's loop over them, same formulas, same stopping test; its
    results agree with scikit-learn's to round-off (tested against it). After
    EM the component started at ``pinned`` gets ``pinned`` back as its mean, as
    in the authors' code, so that the regression passes through it.

    Parameters
    ----------
    data : ndarray, shape (N, 2 d)
    n_components : int
        K >= 1 (K = 1 is the pinned component alone).
    pinned : ndarray, shape (2 d,)
    reg_covar, max_iter, tol, random_state
        As in :class:`sklearn.mixture.GaussianMixture`.

    Returns
    -------
    priors (K,), means (K, 2 d), covariances (K, 2 d, 2 d), n_iter, converged
        The pinned component is the last.
    """
    # scikit-learn is imported here, not with the module: it is the slowest import of
    # the package, and `spd-eval --help` or a DMP never needs it.
    from sklearn.cluster import KMeans

    if n_components > 1:
        km = KMeans(n_components - 1, n_init=1, random_state=random_state).fit(data)
        init = np.vstack([km.cluster_centers_, pinned])
    else:
        init = pinned[None, :]
    labels = KMeans(n_components, n_init=1, random_state=random_state).fit(data).labels_
    resp = np.zeros((data.shape[0], n_components))
    resp[np.arange(data.shape[0]), labels] = 1.0
    with np.errstate(all="ignore"):
        weights, means, covariances, n_iter, converged = em_full(
            data, resp, init, reg_covar=reg_covar, max_iter=max_iter, tol=tol
        )
    if not converged:
        from sklearn.exceptions import ConvergenceWarning

        warnings.warn(
            "Best performing initialization did not converge. Try different init "
            "parameters, or increase max_iter, tol, or check for degenerate data.",
            ConvergenceWarning,
            stacklevel=2,
        )
    means[-1] = pinned
    return weights, means, covariances, n_iter, converged


def em_full(
    x: NDArray[np.float64],
    resp: NDArray[np.float64],
    means_init: NDArray[np.float64],
    *,
    reg_covar: float,
    max_iter: int,
    tol: float,
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64], int, bool]:
    r"""scikit-learn's EM for full covariances, every component at once.

    Starts as :class:`sklearn.mixture.GaussianMixture` with ``means_init``:
    weights :math:`N_k / N` and covariances from the initial responsibilities
    ``resp`` (about their own means), means ``means_init``. Each iteration is an
    E-step (log-responsibilities by the Cholesky factors of the precisions,
    normalized by scikit-learn's ``logsumexp``) then the M-step

    .. math:: N_k = \sum_n r_{nk} + 10\epsilon, \quad \mu_k = \frac{\sum_n r_{nk} x_n}{N_k},
              \quad \Sigma_k = \frac{\sum_n r_{nk} (x_n - \mu_k)(x_n - \mu_k)^T}{N_k}
              + \mathrm{reg}\, I, \quad \pi_k = \frac{N_k}{\sum_j N_j},

    until the mean log-likelihood (of the E-step) changes by less than ``tol``.

    Returns
    -------
    weights : ndarray, shape (K,)
    means : ndarray, shape (K, D)
    covariances : ndarray, shape (K, D, D)
    n_iter : int
        EM iterations run.
    converged : bool
        Whether the change fell below ``tol`` within ``max_iter`` iterations.
    """
    n = x.shape[0]
    nk, _, covariances = _gaussian_parameters(x, resp, reg_covar)
    weights = nk / n
    means = np.array(means_init, dtype=np.float64)
    precisions_chol = _precision_cholesky(covariances)
    lower_bound = -np.inf
    converged = False
    n_iter = 0
    for n_iter in range(1, max_iter + 1):
        previous = lower_bound
        log_resp, lower_bound = _e_step(x, weights, means, precisions_chol)
        nk, means, covariances = _gaussian_parameters(x, np.exp(log_resp), reg_covar)
        weights = nk / np.sum(nk)
        precisions_chol = _precision_cholesky(covariances)
        if abs(lower_bound - previous) < tol:
            converged = True
            break
    return weights, means, covariances, n_iter, converged


def _gaussian_parameters(
    x: NDArray[np.float64], resp: NDArray[np.float64], reg_covar: float
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """:math:`N_k`, means and regularized covariances of :func:`em_full`'s M-step."""
    nk = resp.sum(axis=0) + 10 * np.finfo(np.float64).eps
    means = (resp.T @ x) / nk[:, None]
    diff = x[None] - means[:, None]
    covariances = (np.swapaxes(diff * resp.T[..., None], -1, -2) @ diff) / nk[:, None, None]
    dim = x.shape[1]
    covariances.reshape(len(nk), -1)[:, :: dim + 1] += reg_covar
    return nk, means, covariances


def _precision_cholesky(covariances: NDArray[np.float64]) -> NDArray[np.float64]:
    r""":math:`L^{-T}` for :math:`\Sigma = L L^T`: :math:`\Sigma^{-1} = L^{-T} L^{-1}`."""
    try:
        chol = np.linalg.cholesky(covariances)
    except np.linalg.LinAlgError:
        raise ValueError(
            "Fitting the mixture model failed because some components have ill-defined "
            "empirical covariance (for instance caused by singleton or collapsed samples). "
            "Try to decrease the number of components, increase reg_covar, or scale the "
            "input data."
        ) from None
    eye = np.broadcast_to(np.eye(covariances.shape[-1]), covariances.shape)
    return np.swapaxes(np.linalg.solve(chol, eye), -1, -2)


def _e_step(
    x: NDArray[np.float64],
    weights: NDArray[np.float64],
    means: NDArray[np.float64],
    precisions_chol: NDArray[np.float64],
) -> tuple[NDArray[np.float64], float]:
    """Log-responsibilities (N, K) and the mean log-likelihood of :func:`em_full`."""
    dim = x.shape[1]
    log_det = np.log(np.diagonal(precisions_chol, axis1=-2, axis2=-1)).sum(axis=-1)
    y = x @ precisions_chol - (means[:, None, :] @ precisions_chol)
    log_prob = np.sum(np.square(y), axis=-1).T
    weighted = -0.5 * (dim * np.log(2 * np.pi) + log_prob) + log_det + np.log(weights)
    norm = _logsumexp_rows(weighted)
    return weighted - norm[:, None], float(np.mean(norm))


def _logsumexp_rows(a: NDArray[np.float64]) -> NDArray[np.float64]:
    """scikit-learn's ``logsumexp`` over the rows: the maxima apart, then ``log1p``."""
    top = a.max(axis=1, keepdims=True)
    is_top = a == top
    rest = np.where(is_top, -np.inf, a)
    count = is_top.sum(axis=1, keepdims=True, dtype=np.float64)
    shift = np.where(np.isfinite(top), top, 0.0)
    total = np.exp(rest - shift).sum(axis=1, keepdims=True)
    total = np.where(total == 0, total, total / count)
    return (np.log1p(total) + np.log(count) + top)[:, 0]


def _responsibilities(
    x: NDArray[np.float64], gmr: ConditionalGMM
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """``h`` (B, K), deviations ``x - mu_in`` (B, K, d) and ``b`` (B, K, d)."""
    diff = x[:, None, :] - gmr.mu_in[None]
    b = np.einsum("kij,bkj->bki", gmr.precision_in, diff)
    log_w = gmr.log_norm[None] - 0.5 * np.einsum("bki,bki->bk", diff, b)
    log_w -= log_w.max(axis=1, keepdims=True)
    h = np.exp(log_w)
    h /= h.sum(axis=1, keepdims=True)
    return h, diff, b


def conditional(
    x: NDArray[np.float64], gmr: ConditionalGMM, *, jacobian: bool = False
) -> tuple[NDArray[np.float64], NDArray[np.float64] | None]:
    """GMR mean :math:`\\phi(x)` and optionally its Jacobian (module docstring).

    Parameters
    ----------
    x : ndarray, shape (B, d)
    gmr : ConditionalGMM
    jacobian : bool

    Returns
    -------
    y : ndarray, shape (B, d)
    J : ndarray, shape (B, d, d) or None
        ``J[b, i, j]`` is :math:`\\partial \\phi_i / \\partial x_j` at ``x[b]``.
    """
    h, diff, b = _responsibilities(x, gmr)
    m = gmr.mu_out[None] + np.einsum("kij,bkj->bki", gmr.gain, diff)
    y = np.einsum("bk,bki->bi", h, m)
    if not jacobian:
        return y, None
    b_bar = np.einsum("bk,bki->bi", h, b)
    jac = np.einsum("bk,kij->bij", h, gmr.gain) + np.einsum(
        "bk,bki,bkj->bij", h, m, b_bar[:, None, :] - b
    )
    return y, jac


def invert(
    target: NDArray[np.float64],
    forward: ConditionalGMM,
    offset: NDArray[np.float64],
    guess: NDArray[np.float64],
    *,
    max_iter: int = 50,
    tol: float = 1e-12,
    identity: bool = False,
) -> tuple[NDArray[np.float64], float]:
    """Solve :math:`\\phi(x) - c = y` for ``x`` by damped Newton steps.

    Parameters
    ----------
    target : ndarray, shape (d,)
        :math:`y`.
    forward : ConditionalGMM
    offset : ndarray, shape (d,)
        :math:`c` (:math:`\\phi(0)`, so that the shifted map fixes the origin).
    guess : ndarray, shape (d,)
        Starting point (the reverse regression of ``target``).
    max_iter : int
    tol : float
        Stop when the residual norm is below ``tol * max(1, |y|)``.

    Returns
    -------
    x : ndarray, shape (d,)
        The best point found.
    residual : float
        :math:`\\|\\phi(x) - c - y\\|`; zero to round-off where the map is
        invertible near the path of the iteration.
    """
    x = guess.astype(np.float64, copy=True)
    scale = max(1.0, float(np.linalg.norm(target)))

    def residual_at(point: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray | None]:
        y, jac = conditional(point[None], forward, jacobian=True)
        if identity:
            return y[0] - offset + point - target, jac[0] + np.eye(point.size)  # type: ignore[index]
        return y[0] - offset - target, jac[0]  # type: ignore[index]

    r, jac = residual_at(x)
    norm = float(np.linalg.norm(r))
    for _ in range(max_iter):
        if norm <= tol * scale:
            break
        try:
            step = np.linalg.solve(jac, -r)
        except np.linalg.LinAlgError:
            step = -jac.T @ r
        accepted = False
        for _ in range(30):
            trial = x + step
            r_trial, jac_trial = residual_at(trial)
            n_trial = float(np.linalg.norm(r_trial))
            if n_trial < norm:
                x, r, jac, norm = trial, r_trial, jac_trial, n_trial
                accepted = True
                break
            step = 0.5 * step
        if not accepted:
            break
    return x, norm
