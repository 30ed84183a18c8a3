"""Tests of the Riemannian GMM/GMR numerics (methods.gmr.riemannian_gmm)."""

from __future__ import annotations

import warnings

import numpy as np
import pytest
from scipy.special import logsumexp
from scipy.stats import multivariate_normal
from sklearn.mixture import GaussianMixture

from methods.gmr import riemannian_gmm as g
from spd_envs.geometry import kernels
from spd_envs.manifold import (
    ConvergenceError,
    affine_invariant,
    geodesic,
    invsqrtm,
    log_map,
    logm,
    mat,
    random_spd,
    sqrtm,
    transport,
    vec,
)
from spd_envs.mass_spring_damper.demos import rotating_stiffness, rotating_stiffness_profile


def _random_params(rng: np.random.Generator, k: int, m: int) -> g.GMMParams:
    d = 1 + m * (m + 1) // 2
    a = rng.standard_normal((k, d, d))
    cov = a @ np.swapaxes(a, -1, -2) + 0.5 * np.eye(d)
    priors = rng.uniform(0.5, 1.5, k)
    return g.GMMParams(
        priors / priors.sum(), rng.uniform(0, 1, k), random_spd(m, k, rng=rng, cond=5.0), cov
    )


def _spread_data(seed: int = 0, n_demos: int = 6) -> tuple[np.ndarray, np.ndarray]:
    """Several perturbed rotating-stiffness demos: samples with a genuine spread."""
    rng = np.random.default_rng(seed)
    t = 0.02 * np.arange(60)
    ts, xs = [], []
    for _ in range(n_demos):
        lam = (400 * np.exp(0.2 * rng.standard_normal()), 100 * np.exp(0.2 * rng.standard_normal()))
        angle = np.pi / 2 * (1 + 0.2 * rng.standard_normal())
        xs.append(rotating_stiffness_profile(t, eigenvalues=lam, angle=angle))
        ts.append(t)
    return np.concatenate(ts), np.concatenate(xs)


# --------------------------------------------------------------------- coordinates


@pytest.mark.parametrize("m", [1, 2, 3])
def test_private_mandel_matches_manifold(m):
    rng = np.random.default_rng(1)
    s = rng.standard_normal((4, 5, m, m))
    s = s + np.swapaxes(s, -1, -2)
    np.testing.assert_allclose(kernels.vec(s), vec(s), rtol=0, atol=1e-14)
    np.testing.assert_allclose(kernels.mat(vec(s), m), mat(vec(s)), rtol=0, atol=1e-14)


@pytest.mark.parametrize("m", [2, 3])
def test_congruence_matrix(m):
    rng = np.random.default_rng(2)
    a = rng.standard_normal((3, m, m))
    s = rng.standard_normal((3, m, m))
    s = s + np.swapaxes(s, -1, -2)
    lmat = g.congruence_matrix(a)
    n = m * (m + 1) // 2
    assert lmat.shape == (3, n, n)
    np.testing.assert_allclose(
        np.einsum("kij,kj->ki", lmat, vec(s)), vec(a @ s @ np.swapaxes(a, -1, -2)), atol=1e-12
    )
    q, _ = np.linalg.qr(a)
    lq = g.congruence_matrix(q)
    np.testing.assert_allclose(
        lq @ np.swapaxes(lq, -1, -2), np.broadcast_to(np.eye(n), lq.shape), atol=1e-12
    )


@pytest.mark.parametrize("m", [2, 3])
def test_tangent_coordinates_are_whitened_log_maps(m):
    rng = np.random.default_rng(3)
    x = random_spd(m, 7, rng=rng, cond=20.0)
    means = random_spd(m, 3, rng=rng, cond=20.0)
    t, mt = rng.uniform(0, 1, 7), rng.uniform(0, 1, 3)
    u = g.tangent_coordinates(t, x, mt, means)
    w = invsqrtm(means)[:, None]
    expected = vec(w @ log_map(means[:, None], x[None]) @ w)
    np.testing.assert_allclose(u[..., 1:], expected, atol=1e-11)
    np.testing.assert_allclose(u[..., 0], t[None] - mt[:, None], atol=1e-15)
    # whitened coordinates: the Euclidean norm is the affine-invariant distance
    np.testing.assert_allclose(
        np.linalg.norm(u[..., 1:], axis=-1), affine_invariant(means[:, None], x[None]), rtol=1e-10
    )


# --------------------------------------------------------------------- E-step


def test_log_gaussian_matches_scipy():
    rng = np.random.default_rng(4)
    params = _random_params(rng, 3, 2)
    u = rng.standard_normal((3, 9, 4))
    got = g.log_gaussian(u, params.covariances)
    for k in range(3):
        ref = multivariate_normal(np.zeros(4), params.covariances[k]).logpdf(u[k])
        np.testing.assert_allclose(got[:, k], ref, rtol=1e-12)


@pytest.mark.parametrize("m", [2, 3])
def test_e_step_matches_scipy_on_tangent_data(m):
    rng = np.random.default_rng(5)
    params = _random_params(rng, 4, m)
    x = random_spd(m, 30, rng=rng, cond=5.0)
    t = rng.uniform(0, 1, 30)
    avg, resp, log_prob = g.e_step(t, x, params)
    log_joint = np.empty((30, 4))
    for k in range(4):
        w = invsqrtm(params.means_X[k])
        u = np.column_stack([t - params.means_t[k], vec(w @ log_map(params.means_X[k], x) @ w)])
        log_joint[:, k] = np.log(params.priors[k]) + multivariate_normal(
            np.zeros(u.shape[1]), params.covariances[k]
        ).logpdf(u)
    ref = logsumexp(log_joint, axis=1)
    np.testing.assert_allclose(log_prob, ref, rtol=1e-10)
    np.testing.assert_allclose(resp, np.exp(log_joint - ref[:, None]), atol=1e-12)
    assert avg == pytest.approx(ref.mean(), rel=1e-12)


def test_e_step_far_from_all_components_has_no_nan():
    rng = np.random.default_rng(6)
    params = _random_params(rng, 3, 2)
    x = random_spd(2, 5, rng=rng)
    avg, resp, _ = g.e_step(np.full(5, 1e4), x, params)
    assert np.isfinite(avg)
    np.testing.assert_allclose(resp.sum(axis=1), 1.0)


# --------------------------------------------------------------------- EM


def test_constant_spd_part_reduces_to_sklearn():
    """Constant SPD samples: the model is the Euclidean GMM of (t, 0)."""
    rng = np.random.default_rng(7)
    t = np.sort(np.concatenate([rng.normal(0, 0.3, 80), rng.normal(2, 0.5, 120)]))
    c = random_spd(2, rng=rng, cond=4.0)
    x = np.broadcast_to(c, (t.size, 2, 2))
    reg = 1e-6
    resp0 = g.init_responsibilities(t, x, 2, "time")
    init, _, _ = g.m_step(t, x, resp0, reg=reg)
    features = np.column_stack([t, np.zeros((t.size, 3))])
    gm = GaussianMixture(
        2,
        reg_covar=reg,
        tol=1e-14,
        max_iter=5,
        weights_init=init.priors,
        means_init=np.column_stack([init.means_t, np.zeros((2, 3))]),
        precisions_init=np.linalg.inv(init.covariances),
    )
    # Later, near convergence, the generalized-EM safeguard may keep the previous
    # parameters where diagonal loading would lower Q; the first steps are plain EM.
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        gm.fit(features)
        fit = g.fit_gmm(t, x, 2, reg=reg, tol=1e-14, max_iter=5)
    assert gm.n_iter_ == fit.n_iter == 5  # same number of M-steps, neither converged
    p = fit.params
    np.testing.assert_allclose(p.priors, gm.weights_, rtol=1e-9)
    np.testing.assert_allclose(p.means_t, gm.means_[:, 0], rtol=1e-9)
    np.testing.assert_allclose(p.covariances, gm.covariances_, rtol=1e-9, atol=1e-14)
    np.testing.assert_allclose(p.means_X, np.broadcast_to(c, (2, 2, 2)), rtol=1e-12)
    avg, resp, _ = g.e_step(t, x, p)
    np.testing.assert_allclose(resp, gm.predict_proba(features), atol=1e-9)
    assert avg == pytest.approx(gm.score(features), rel=1e-10)


def test_small_spread_agrees_with_euclidean_gmm_on_log_features():
    """SPD part of small spread around I: tangent data ~ vec(logm X)."""
    rng = np.random.default_rng(8)
    t = np.sort(rng.uniform(0, 1, 300))
    z = np.column_stack([np.sin(3 * t), np.cos(2 * t), t]) + 0.3 * rng.standard_normal((300, 3))
    eps = 1e-4
    logs = eps * z
    x = _expm_sym(mat(logs))
    features = np.column_stack([t, logs])
    reg = 1e-6 * eps**2
    resp0 = g.init_responsibilities(t, x, 3, "time")
    init, _, _ = g.m_step(t, x, resp0, reg=reg)
    p = init
    avg, resp, _ = g.e_step(t, x, p)
    ref = GaussianMixture(3, reg_covar=reg)
    ref.weights_, ref.means_ = p.priors, np.column_stack([p.means_t, vec(_logm_sym(p.means_X))])
    ref.covariances_ = p.covariances
    ref.precisions_cholesky_ = np.linalg.cholesky(np.linalg.inv(p.covariances))
    np.testing.assert_allclose(resp, ref.predict_proba(features), atol=1e-3)
    assert avg == pytest.approx(ref.score(features), rel=1e-3)


def _expm_sym(s):
    w, v = np.linalg.eigh(s)
    return (v * np.exp(w)[..., None, :]) @ np.swapaxes(v, -1, -2)


def _logm_sym(s):
    w, v = np.linalg.eigh(s)
    return (v * np.log(w)[..., None, :]) @ np.swapaxes(v, -1, -2)


@pytest.mark.filterwarnings("ignore:EM did not converge")
@pytest.mark.parametrize("n_states", [2, 4, 10])
@pytest.mark.parametrize("reg", [1e-3, 1e-6])
def test_loglik_non_decreasing_on_single_noiseless_demo(n_states, reg):
    demo = rotating_stiffness(n_samples=200)
    fit = g.fit_gmm(demo.t, demo.X, n_states, reg=reg, tol=1e-10, max_iter=60)
    assert np.all(np.diff(fit.loglik) >= -1e-10 * np.abs(fit.loglik[1:]))
    assert fit.loglik.size == fit.n_iter + 1
    assert np.all(np.isfinite(fit.params.covariances))


@pytest.mark.parametrize("init", ["time", "kmeans"])
def test_loglik_non_decreasing_and_converges_on_spread_data(init):
    t, x = _spread_data()
    fit = g.fit_gmm(t, x, 4, init=init, random_state=0, tol=1e-7, max_iter=500)
    assert fit.converged
    assert np.all(np.diff(fit.loglik) >= -1e-10 * np.abs(fit.loglik[1:]))
    assert fit.loglik[-1] > fit.loglik[0]
    # the last entry is the likelihood of the returned parameters
    assert g.e_step(t, x, fit.params)[0] == pytest.approx(fit.loglik[-1], rel=1e-12)


def test_em_is_invariant_under_congruence():
    """Whitened coordinates make the model affine-invariant: X -> A X A^T."""
    t, x = _spread_data(1, n_demos=3)
    a = np.array([[2.0, 0.3], [-0.5, 0.7]])
    fit = g.fit_gmm(t, x, 3, tol=1e-8)
    moved = g.fit_gmm(t, a @ x @ a.T, 3, tol=1e-8)
    np.testing.assert_allclose(moved.loglik, fit.loglik, rtol=1e-7)
    np.testing.assert_allclose(moved.params.means_X, a @ fit.params.means_X @ a.T, rtol=1e-6)
    q = g.gmr(t[:50], fit.params)[0]
    q_moved = g.gmr(t[:50], moved.params)[0]
    assert np.max(affine_invariant(q_moved, a @ q @ a.T)) < 1e-6


def test_kmeans_init_is_seeded():
    t, x = _spread_data(2)
    r1 = g.init_responsibilities(t, x, 5, "kmeans", random_state=3)
    r2 = g.init_responsibilities(t, x, 5, "kmeans", random_state=3)
    np.testing.assert_array_equal(r1, r2)
    np.testing.assert_array_equal(r1.sum(axis=1), 1.0)
    assert np.all(r1.sum(axis=0) > 0)


def test_time_init_bins():
    t = np.linspace(0.0, 1.0, 10)
    x = np.broadcast_to(np.eye(2), (10, 2, 2))
    resp = g.init_responsibilities(t, x, 3, "time")
    np.testing.assert_array_equal(np.argmax(resp, axis=1), [0, 0, 0, 1, 1, 1, 2, 2, 2, 2])


def test_empty_component_dropped_with_warning_in_m_step():
    t, x = _spread_data(3, n_demos=2)
    resp = g.init_responsibilities(t, x, 3, "time")
    resp[:, 0] += resp[:, 1]
    resp[:, 1] = 0.0
    with pytest.warns(g.EmptyComponentWarning, match=r"components \[1\]"):
        params, kept, u = g.m_step(t, x, resp, reg=1e-6)
    np.testing.assert_array_equal(kept, [True, False, True])
    assert params.priors.shape == (2,) and u.shape[0] == 2
    assert all(np.all(np.isfinite(a)) for a in params)
    assert params.priors.sum() == pytest.approx(1.0)


def test_empty_time_bin_dropped_in_fit():
    """A gap in time leaves the middle bin empty at initialization."""
    t = np.concatenate([np.linspace(0, 1, 30), np.linspace(10, 11, 30)])
    x = rotating_stiffness_profile(np.linspace(0, 1, 60))
    with pytest.warns(g.EmptyComponentWarning):
        fit = g.fit_gmm(t, x, 3)
    assert fit.params.priors.size == 2
    assert np.all(np.isfinite(fit.loglik))


# --------------------------------------------------------------------- GMR


@pytest.mark.parametrize("m", [2, 3])
def test_gmr_one_state_recovers_a_geodesic(m):
    """Samples on a geodesic, uniform in time: GMR with one state is exact."""
    rng = np.random.default_rng(9)
    a, b = random_spd(m, 2, rng=rng, cond=8.0)
    t = np.linspace(0.0, 1.0, 41)
    x = geodesic(a, b, t)
    fit = g.fit_gmm(t, x, 1, reg=1e-14)
    q, _, n_iter = g.gmr(t, fit.params)
    assert np.max(affine_invariant(q, x)) < 1e-7
    assert np.all(n_iter >= 1)


def test_gmr_batch_equals_one_time_at_a_time():
    demo = rotating_stiffness(n_samples=100)
    params = g.fit_gmm(demo.t, demo.X, 5).params
    q = g.gmr(demo.t, params)[0]
    single = np.stack([g.gmr(demo.t[i : i + 1], params)[0][0] for i in range(0, 100, 7)])
    np.testing.assert_allclose(single, q[::7], rtol=1e-12)


def test_gmr_one_state_covariance_is_transported_schur_complement():
    t, x = _spread_data(4, n_demos=3)
    params = g.fit_gmm(t, x, 1).params
    query = np.linspace(-0.5, 1.5, 9)
    mean, cov, _ = g.gmr(query, params, return_cov=True)
    s = params.covariances[0]
    schur = s[1:, 1:] - np.outer(s[1:, 0], s[0, 1:]) / s[0, 0]
    # transport in whitened coordinates is orthogonal: same spectrum at every time
    np.testing.assert_allclose(
        np.linalg.eigvalsh(cov), np.broadcast_to(np.linalg.eigvalsh(schur), (9, 3)), rtol=1e-8
    )
    # at the component mean's time the estimate is the mean and cov the Schur complement
    m0, c0, _ = g.gmr(params.means_t, params, return_cov=True)
    np.testing.assert_allclose(m0[0], params.means_X[0], rtol=1e-10)
    np.testing.assert_allclose(c0[0], schur, rtol=1e-8, atol=1e-14)


def test_gmr_mixture_covariance_is_symmetric_psd():
    demo = rotating_stiffness(n_samples=100)
    params = g.fit_gmm(demo.t, demo.X, 4).params
    _, cov, _ = g.gmr(demo.t, params, return_cov=True)
    np.testing.assert_allclose(cov, np.swapaxes(cov, -1, -2), atol=0)
    assert np.linalg.eigvalsh(cov).min() > 0


def test_time_responsibilities_outside_range():
    demo = rotating_stiffness(n_samples=100)
    params = g.fit_gmm(demo.t, demo.X, 4).params
    h = g.time_responsibilities(np.array([-1e3, -1.0, 5.0, 1e3]), params)
    assert np.all(np.isfinite(h))
    np.testing.assert_allclose(h.sum(axis=1), 1.0)
    first, last = np.argmin(params.means_t), np.argmax(params.means_t)
    assert np.argmax(h[1]) == first and np.argmax(h[2]) == last


def test_gmr_extrapolates_along_the_boundary_regression_line():
    """Past the data, GMR follows the last component's conditional mean."""
    demo = rotating_stiffness(n_samples=100)
    params = g.fit_gmm(demo.t, demo.X, 4).params
    k = np.argmax(params.means_t)
    query = np.array([demo.t[-1] + 0.3])
    assert g.time_responsibilities(query, params)[0, k] > 1 - 1e-9
    s = params.covariances[k]
    slope = mat(s[1:, 0] / s[0, 0])
    root = sqrtm(params.means_X[k])
    line = root @ _expm_sym((query[0] - params.means_t[k]) * slope) @ root
    q = g.gmr(query, params)[0][0]
    assert affine_invariant(q, line) < 1e-6


def test_gmr_warns_when_not_converged():
    demo = rotating_stiffness(n_samples=50)
    params = g.fit_gmm(demo.t, demo.X, 4).params
    with pytest.warns(UserWarning, match="GMR did not reach"):
        g.gmr(demo.t, params, max_iter=1, tol=1e-14)


# --------------------------------------------------------------------- bad input


def _data():
    demo = rotating_stiffness(n_samples=20)
    return np.array(demo.t), np.array(demo.X)


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(n_states=21), "n_states must be <= the number of samples"),
        (dict(n_states=0), "n_states must be an integer >= 1"),
        (dict(n_states=2.5), "n_states must be an integer"),
        (dict(max_iter=0), "max_iter"),
        (dict(tol=-1.0), "tol must be a finite number > 0"),
        (dict(reg=float("nan")), "reg must be a finite number >= 0"),
        (dict(init="random"), "init must be 'time' or 'kmeans'"),
        (dict(random_state="seed"), "random_state must be None or an int"),
        (dict(mean_tol=0.0), "mean_tol"),
    ],
)
def test_fit_gmm_bad_hyper_parameters(kwargs, match):
    t, x = _data()
    kwargs = {"n_states": 2, **kwargs}
    with pytest.raises(ValueError, match=match):
        g.fit_gmm(t, x, **kwargs)


def test_fit_gmm_bad_data():
    t, x = _data()
    bad = x.copy()
    bad[3, 0, 0] = np.nan
    with pytest.raises(ValueError, match="X must contain only finite values"):
        g.fit_gmm(t, bad, 2)
    bad = x.copy()
    bad[4] = -bad[4]
    with pytest.raises(ValueError, match="symmetric positive definite.*index 4"):
        g.fit_gmm(t, bad, 2)
    with pytest.raises(ValueError, match="X must have shape"):
        g.fit_gmm(t[:-1], x, 2)
    with pytest.raises(ValueError, match="t must have shape"):
        g.fit_gmm(t[:, None], x, 2)
    t_nan = t.copy()
    t_nan[2] = np.inf
    with pytest.raises(ValueError, match="t must be finite.*index 2"):
        g.fit_gmm(t_nan, x, 2)


def test_fit_gmm_singular_covariance_says_increase_reg():
    t = np.linspace(0, 1, 10)
    x = np.broadcast_to(np.eye(2), (10, 2, 2))
    with pytest.raises(ValueError, match="increase reg"):
        g.fit_gmm(t, x, 2, reg=0.0)


def test_gmr_bad_times():
    t, x = _data()
    params = g.fit_gmm(t, x, 2).params
    with pytest.raises(ValueError, match="t must be a finite array"):
        g.gmr(np.array([0.0, np.nan]), params)
    with pytest.raises(ValueError, match="t must be a finite array"):
        g.gmr(np.zeros((2, 2)), params)


def test_three_by_three_profile():
    demo = rotating_stiffness(n_samples=120, eigenvalues=(400.0, 200.0, 100.0))
    fit = g.fit_gmm(demo.t, demo.X, 6)
    mean, cov, _ = g.gmr(demo.t, fit.params, return_cov=True)
    assert np.mean(affine_invariant(mean, demo.X)) < 0.05
    assert cov.shape == (120, 6, 6) and np.linalg.eigvalsh(cov).min() > 0


@pytest.mark.parametrize("m", [2, 3])
def test_apply_many_matches_manifold_functions(m):
    x = random_spd(m, (4, 3), rng=np.random.default_rng(10), cond=50.0)
    root, log = kernels.apply_many(x, (np.sqrt, np.log))
    np.testing.assert_allclose(root, sqrtm(x), rtol=1e-10)
    np.testing.assert_allclose(log, logm(x), atol=1e-12)
    (exp,) = kernels.apply_many(np.eye(m)[None], (np.exp,))
    np.testing.assert_allclose(exp[0], np.e * np.eye(m))


def test_empty_component_dropped_mid_em_with_safeguard():
    t, x = _spread_data(5, n_demos=2)
    params, _, u = g.m_step(t, x, g.init_responsibilities(t, x, 3, "time"), reg=1e-6)
    _, resp, _ = g.e_step(t, x, params, u)
    resp[:, 0] += resp[:, 2]
    resp[:, 2] = 0.0
    with pytest.warns(g.EmptyComponentWarning, match=r"components \[2\]"):
        new, kept, u_new = g.m_step(t, x, resp, reg=1e-6, previous=(params, u))
    np.testing.assert_array_equal(kept, [True, True, False])
    assert new.means_X.shape == (2, 2, 2) and u_new.shape == (2, t.size, 4)
    np.testing.assert_allclose(
        u_new, g.tangent_coordinates(t, x, new.means_t, new.means_X), atol=1e-12
    )
    assert all(np.all(np.isfinite(a)) for a in new)


def test_gmr_fixed_point_and_covariance_with_public_geometry():
    """Recompute the GMR conditions at the returned mean with manifold.transport."""
    t, x = _spread_data(6, n_demos=3)
    params = g.fit_gmm(t, x, 3).params
    query = np.array([0.37])
    mean, cov, _ = g.gmr(query, params, return_cov=True)
    q = mean[0]
    iq = invsqrtm(q)
    h = g.time_responsibilities(query, params)[0]
    n = 3
    basis = mat(np.eye(n))
    total = np.zeros((n, n))
    us = []
    for k in range(3):
        mk, s = params.means_X[k], params.covariances[k]
        rk = sqrtm(mk)
        slope = rk @ mat(s[1:, 0] / s[0, 0]) @ rk  # plain tangent vector at M_k
        plain = log_map(q, mk) + (query[0] - params.means_t[k]) * transport(mk, q, slope)
        us.append(vec(iq @ plain @ iq))
        lk = np.column_stack([vec(iq @ transport(mk, q, rk @ e @ rk) @ iq) for e in basis])
        schur = s[1:, 1:] - np.outer(s[1:, 0], s[0, 1:]) / s[0, 0]
        total += h[k] * (lk @ schur @ lk.T + np.outer(us[-1], us[-1]))
    delta = np.einsum("k,ki->i", h, np.array(us))
    assert np.linalg.norm(delta) < 1e-8  # the mean is the fixed point of the iteration
    np.testing.assert_allclose(cov[0], total - np.outer(delta, delta), rtol=1e-8, atol=1e-14)


def test_m_step_means_are_converged_frechet_means_on_spread_data():
    # cond 1e3 samples: the unit Gauss-Newton step diverged here
    x = random_spd(2, 30, rng=np.random.default_rng(2), cond=1e3)
    t = np.linspace(0.0, 1.0, 30)
    resp = np.random.default_rng(0).dirichlet(np.ones(3), size=30)
    params, _, _ = g.m_step(t, x, resp, reg=1e-6)
    weights = (resp / resp.sum(axis=0)).T
    for k in range(3):
        gradient = np.einsum("n,nij->ij", weights[k], log_map(params.means_X[k], x))
        root_inv = invsqrtm(params.means_X[k])
        assert np.linalg.norm(root_inv @ gradient @ root_inv) < 1e-8


def test_initial_m_step_raises_on_an_unconverged_mean():
    x = random_spd(2, 30, rng=np.random.default_rng(2), cond=1e3)
    resp = np.ones((30, 1))
    with pytest.raises(ConvergenceError, match="mean_max_iter=1"):
        g.m_step(np.linspace(0.0, 1.0, 30), x, resp, reg=1e-6, mean_max_iter=1)


# ------------------------------------------------------------ EM on the pairs that matter


def _spread_data_3x3(seed: int = 0, n_demos: int = 5) -> tuple[np.ndarray, np.ndarray]:
    """Perturbed 3x3 rotating-stiffness demos, each also turned about another axis."""
    rng = np.random.default_rng(seed)
    t = 0.02 * np.arange(80)
    ts, xs = [], []
    for _ in range(n_demos):
        lam = 100 * np.exp(0.2 * rng.standard_normal(3)) * np.array([4.0, 2.0, 1.0])
        x = rotating_stiffness_profile(t, eigenvalues=lam,
                                       angle=np.pi / 2 * (1 + 0.2 * rng.standard_normal()))
        tilt = 0.3 * rng.standard_normal()
        r = np.array([[1, 0, 0], [0, np.cos(tilt), -np.sin(tilt)], [0, np.sin(tilt), np.cos(tilt)]])
        xs.append(r @ x @ r.T)
        ts.append(t)
    return np.concatenate(ts), np.concatenate(xs)


def _dense_em(t, x, n_states, *, reg, tol, max_iter, init="time"):
    """fit_gmm's iteration with the public m_step and e_step, every pair evaluated."""
    resp = g.init_responsibilities(t, x, n_states, init, random_state=0)
    params, _, u = g.m_step(t, x, resp, reg=reg)
    loglik, resp, _ = g.e_step(t, x, params, u)
    history = [loglik]
    for _ in range(max_iter):
        params, _, u = g.m_step(t, x, resp, reg=reg, previous=(params, u))
        loglik, resp, _ = g.e_step(t, x, params, u)
        history.append(loglik)
        if abs(history[-1] - history[-2]) < tol:
            break
    return params, np.asarray(history)


@pytest.mark.parametrize("n_states", [3, 8])
def test_fit_gmm_3x3_on_pairs_matches_every_pair(n_states):
    """The pair-restricted EM of fit_gmm (m >= 3) against the plain one, iteration by iteration."""
    t, x = _spread_data_3x3(3)
    reference, history = _dense_em(t, x, n_states, reg=1e-4, tol=1e-4, max_iter=100)
    fit = g.fit_gmm(t, x, n_states, reg=1e-4, tol=1e-4)
    assert fit.n_iter == history.size - 1
    np.testing.assert_allclose(fit.loglik, history, rtol=1e-11, atol=1e-11)
    for got, want in zip(fit.params, reference):
        np.testing.assert_allclose(got, want, rtol=1e-9, atol=1e-9 * np.abs(want).max())


def test_e_step_on_pairs_bound_and_skips():
    """The time bound is above every exact log-density; skipped pairs have tiny responsibility."""
    rng = np.random.default_rng(4)
    t = np.linspace(0, 1.6, 80)
    x = np.concatenate([rotating_stiffness_profile(
        t, eigenvalues=100 * np.exp(0.2 * rng.standard_normal(3)) * np.array([4.0, 2.0, 1.0]),
        angle=2 * np.pi * (1 + 0.1 * rng.standard_normal())) for _ in range(4)])
    t = np.tile(t, 4)
    p = g.fit_gmm(t, x, 10, reg=1e-4, tol=1e-4).params
    u = g.tangent_coordinates(t, x, p.means_t, p.means_X)
    exact = (g.log_gaussian(u, p.covariances) + np.log(p.priors)).T
    d = p.covariances.shape[-1]
    bound = np.log(p.priors)[:, None] - 0.5 * (
        d * np.log(2 * np.pi) + np.linalg.slogdet(p.covariances)[1][:, None]
        + (t - p.means_t[:, None]) ** 2 / p.covariances[:, :1, 0])
    assert np.all(bound >= exact - 1e-9)
    want_avg, want_resp, _ = g.e_step(t, x, p)
    # as after an M-step: the coordinates known where the responsibilities were above R_MIN
    known = want_resp.T > g.R_MIN
    start = g._Tangents(np.where(known[..., None], u, 0.0), known)
    avg, resp, tangents = g._e_step_pairs(t, x, kernels.apply(x, np.sqrt), p, start)
    assert avg == pytest.approx(want_avg, rel=1e-13)
    np.testing.assert_allclose(resp, want_resp, rtol=0, atol=1e-12)
    skipped = ~tangents.known.T
    assert skipped.mean() > 0.3 and np.all(want_resp[skipped] <= g.R_MIN)
    np.testing.assert_allclose(tangents.u[tangents.known], u[tangents.known], atol=1e-12)


def _safeguard_backs(monkeypatch):
    """Count the components the safeguard sends back to their previous means."""
    backs = []
    choice = g._safeguard_choice

    def counting(*args):
        covariances, back = choice(*args)
        backs.append(int(back.sum()))
        return covariances, back

    monkeypatch.setattr(g, "_safeguard_choice", counting)
    return backs


@pytest.mark.parametrize("n_states, init", [(3, "time"), (8, "time"), (5, "kmeans")])
def test_fit_gmm_2x2_on_windows_matches_every_pair(n_states, init, monkeypatch):
    """The windowed EM of fit_gmm (2x2) against the plain one, iteration by iteration."""
    t, x = _spread_data(0)
    shuffle = np.random.default_rng(1).permutation(t.size)  # fit_gmm sorts by time itself
    t, x = t[shuffle], x[shuffle]
    reference, history = _dense_em(t, x, n_states, reg=1e-4, tol=1e-4, max_iter=100,
                                   init=init)
    backs = _safeguard_backs(monkeypatch)
    monkeypatch.setattr(g, "_WINDOWED_MIN_SAMPLES", 0)  # the data has fewer samples
    fit = g.fit_gmm(t, x, n_states, reg=1e-4, tol=1e-4, init=init, random_state=0)
    assert fit.n_iter == history.size - 1
    np.testing.assert_allclose(fit.loglik, history, rtol=1e-11, atol=1e-11)
    for got, want in zip(fit.params, reference):
        np.testing.assert_allclose(got, want, rtol=1e-9, atol=1e-9 * np.abs(want).max())
    if n_states == 8:
        assert sum(backs) > 0  # the safeguard's return to previous means is exercised


def test_e_step_on_windows_skips_only_negligible_pairs():
    """The windows cover every responsibility above R_MIN; what they leave out is below it."""
    t, x = _spread_data(2)
    p = g.fit_gmm(t, x, 10, reg=1e-4, tol=1e-4).params
    u = g.tangent_coordinates(t, x, p.means_t, p.means_X)
    want_avg, want_resp, _ = g.e_step(t, x, p, u)
    order = np.argsort(t, kind="stable")
    samples = g._sorted_2x2(t[order], x[order])
    # as after an M-step: each window from the first to the last responsibility above R_MIN
    active = want_resp[order].T > g.R_MIN
    lo = active.argmax(axis=1)
    hi = t.size - active[:, ::-1].argmax(axis=1)
    start = g._Windows(lo, hi, [np.swapaxes(u[k, order[a:b]], 0, 1)
                                for k, (a, b) in enumerate(zip(lo, hi))],
                       g.congruence_matrix(invsqrtm(p.means_X)),
                       np.linalg.slogdet(p.means_X)[1])
    avg, resp, windows = g._e_step_windows(samples, p, start)
    assert avg == pytest.approx(want_avg, rel=1e-13)
    np.testing.assert_allclose(resp, want_resp[order], rtol=0, atol=1e-12)
    inside = np.zeros((p.priors.size, t.size), dtype=bool)
    for k, (a, b) in enumerate(zip(windows.lo, windows.hi)):
        assert np.all(windows.lo <= lo) and np.all(windows.hi >= hi)
        inside[k, a:b] = True
        np.testing.assert_allclose(windows.u[k], np.swapaxes(u[k, order[a:b]], 0, 1),
                                   atol=1e-12)
    assert (~inside).mean() > 0.2 and np.all(want_resp[order].T[~inside] <= g.R_MIN)


def test_fit_gmm_2x2_takes_the_windows_from_800_samples(monkeypatch):
    t, x = _spread_data(5, n_demos=14)  # 840 samples
    reference, history = _dense_em(t, x, 10, reg=1e-4, tol=1e-4, max_iter=100)
    calls = []
    windowed = g._m_step_windows
    monkeypatch.setattr(g, "_m_step_windows", lambda *a, **k: calls.append(1) or windowed(*a, **k))
    fit = g.fit_gmm(t, x, 10, reg=1e-4, tol=1e-4)
    assert len(calls) == fit.n_iter + 1 == history.size
    np.testing.assert_allclose(fit.loglik, history, rtol=1e-11, atol=1e-11)
    small = g.fit_gmm(t[:790], x[:790], 10, reg=1e-4, tol=1e-4)
    assert len(calls) == fit.n_iter + 1 and small.n_iter > 0  # the plain steps below 800
