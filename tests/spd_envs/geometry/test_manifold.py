"""Tests of spd_envs.manifold: properties with their source, references, errors."""

from __future__ import annotations

import warnings
from decimal import Decimal, getcontext
from fractions import Fraction

import numpy as np
import pytest
import scipy.linalg
from hypothesis import given, settings
from hypothesis import strategies as st

try:  # pyRiemann >= 0.12 moved the geometry to pyriemann.geometry
    from pyriemann.geometry.distance import distance_logdet, distance_riemann
    from pyriemann.geometry.mean import mean_riemann
except ImportError:  # pragma: no cover - older pyRiemann
    from pyriemann.utils.distance import distance_logdet, distance_riemann
    from pyriemann.utils.mean import mean_riemann

from spd_envs import manifold as mf

SIZES = (2, 3, 6)
BATCHES = ((), (5,), (3, 4))



def spd(m, batch=(), seed=0, cond=20.0):
    return mf.random_spd(m, batch if batch else None, rng=seed, cond=cond, scale=0.5)


def sym(m, batch=(), seed=0, scale=1.0):
    g = np.random.default_rng(seed).standard_normal(batch + (m, m)) * scale
    return 0.5 * (g + np.swapaxes(g, -1, -2))


def ai_inner(base, u, v):
    """Affine-invariant inner product <U, V>_G = tr(G^-1 U G^-1 V)."""
    gi = np.linalg.inv(base)
    return np.trace(gi @ u @ gi @ v, axis1=-2, axis2=-1)


cases = st.tuples(st.sampled_from(SIZES), st.sampled_from(BATCHES), st.integers(0, 2**31 - 1))


# --------------------------------------------------------------------------- maps


@given(cases)
def test_exp_log_are_inverse(case):
    m, batch, seed = case
    base, point = spd(m, batch, seed), spd(m, batch, seed + 1)
    tangent = mf.log_map(base, point)
    np.testing.assert_allclose(mf.exp_map(base, tangent), point, rtol=1e-9, atol=1e-9)
    v = sym(m, batch, seed + 2)
    np.testing.assert_allclose(mf.log_map(base, mf.exp_map(base, v)), v, rtol=1e-8, atol=1e-8)


@given(cases)
def test_transport_of_log_is_minus_log_back(case):
    """B_{G->Q}(Log_G Q) = -Log_Q G: the geodesic's velocity is parallel."""
    m, batch, seed = case
    g, q = spd(m, batch, seed), spd(m, batch, seed + 1)
    np.testing.assert_allclose(
        mf.transport(g, q, mf.log_map(g, q)), -mf.log_map(q, g), rtol=1e-8, atol=1e-8
    )


@given(cases)
def test_transport_is_an_isometry(case):
    """Parallel transport preserves the affine-invariant inner product."""
    m, batch, seed = case
    g, q = spd(m, batch, seed), spd(m, batch, seed + 1)
    u, v = sym(m, batch, seed + 2), sym(m, batch, seed + 3)
    tu, tv = mf.transport(g, q, u), mf.transport(g, q, v)
    np.testing.assert_allclose(ai_inner(q, tu, tv), ai_inner(g, u, v), rtol=1e-8, atol=1e-10)


def test_transport_matrix_is_square_root_of_q_g_inverse():
    g, q, v = spd(3, seed=1), spd(3, seed=2), sym(3, seed=3)
    c = scipy.linalg.sqrtm(q @ np.linalg.inv(g)).real
    np.testing.assert_allclose(mf.transport(g, q, v), c @ v @ c.T, rtol=1e-9, atol=1e-10)


def test_transport_to_itself_is_identity():
    g, v = spd(3, (4,), seed=5), sym(3, (4,), seed=6)
    np.testing.assert_allclose(mf.transport(g, g, v), v, atol=1e-12)


@given(cases)
def test_geodesic_end_points_and_midpoint(case):
    m, batch, seed = case
    a, b = spd(m, batch, seed), spd(m, batch, seed + 1)
    np.testing.assert_allclose(mf.geodesic(a, b, 0.0), a, rtol=1e-10, atol=1e-10)
    np.testing.assert_allclose(mf.geodesic(a, b, 1.0), b, rtol=1e-9, atol=1e-9)
    mid = mf.geodesic(a, b, 0.5)
    np.testing.assert_allclose(
        mf.affine_invariant(a, mid), 0.5 * mf.affine_invariant(a, b), rtol=1e-8, atol=1e-10
    )


def test_geodesic_broadcasts_times():
    a, b = spd(2, seed=1), spd(2, seed=2)
    path = mf.geodesic(a, b, np.linspace(0, 1, 7))
    assert path.shape == (7, 2, 2)
    np.testing.assert_allclose(path[3], mf.exp_map(a, 0.5 * mf.log_map(a, b)), atol=1e-10)


def test_maps_broadcast_base_over_points():
    base = spd(3, seed=0)
    points = spd(3, (2, 5), seed=1)
    out = mf.log_map(base, points)
    assert out.shape == (2, 5, 3, 3)
    np.testing.assert_allclose(out[1, 3], mf.log_map(base, points[1, 3]), atol=1e-12)


# --------------------------------------------------------------------------- matrix functions


@pytest.mark.parametrize("m", SIZES)
def test_matrix_functions_agree_with_scipy(m):
    x = spd(m, seed=m)
    s = sym(m, seed=m + 1)
    np.testing.assert_allclose(mf.logm(x), scipy.linalg.logm(x).real, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(mf.sqrtm(x), scipy.linalg.sqrtm(x).real, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(mf.expm(s), scipy.linalg.expm(s), rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(mf.invsqrtm(x) @ mf.sqrtm(x), np.eye(m), atol=1e-10)
    np.testing.assert_allclose(mf.powm(x, 3.0), x @ x @ x, rtol=1e-9)


def test_hand_computed_references():
    np.testing.assert_allclose(mf.logm(np.diag([1.0, 4.0])), np.diag([0.0, 2 * np.log(2)]))
    np.testing.assert_allclose(mf.sqrtm(np.diag([4.0, 9.0])), np.diag([2.0, 3.0]))
    # [[2, 1], [1, 2]] has eigenvalues 1 and 3 with eigenvectors (1, -1) and (1, 1).
    a = np.array([[2.0, 1.0], [1.0, 2.0]])
    half = 0.5 * np.log(3.0)
    np.testing.assert_allclose(mf.logm(a), [[half, half], [half, half]], atol=1e-15)
    # Log-Euclidean: ||diag(0, 2 ln 2) - 0||_F = 2 ln 2; AI distance identical for diagonals.
    assert mf.log_euclidean(np.eye(2), np.diag([1.0, 4.0])) == pytest.approx(2 * np.log(2))
    assert mf.affine_invariant(np.eye(2), np.diag([1.0, 4.0])) == pytest.approx(2 * np.log(2))
    # JBLD(I, diag(1, 4)) = log det(diag(1, 2.5)) - 0.5 log 4 = log 2.5 - log 2.
    assert mf.jbld(np.eye(2), np.diag([1.0, 4.0])) == pytest.approx(np.log(1.25))


def test_exp_map_at_identity_is_expm():
    s = sym(3, (4,), seed=9)
    np.testing.assert_allclose(mf.exp_map(np.eye(3), s), mf.expm(s), atol=1e-12)


def test_repeated_eigenvalues_two_by_two():
    """The 2x2 closed form has no eigenvector when r = 0; f(cI) = f(c) I."""
    x = np.array([[3.0, 0.0], [0.0, 3.0]])
    np.testing.assert_allclose(mf.logm(x), np.log(3.0) * np.eye(2), atol=1e-15)
    nearly = x + np.array([[1e-13, 1e-14], [1e-14, 0.0]])
    np.testing.assert_allclose(mf.logm(nearly), scipy.linalg.logm(nearly).real, atol=1e-12)


@pytest.mark.parametrize("m", SIZES)
@pytest.mark.parametrize("cond", [1e6, 1e10])
def test_ill_conditioned_inputs_stay_accurate(m, cond):
    """logm and Exp(Log) keep eps * cond accuracy; documented tolerance 1e-5 at cond 1e10.

    The reference logm is built from known eigenpairs, independently of any solver.
    """
    rng = np.random.default_rng(3)
    q, _ = np.linalg.qr(rng.standard_normal((10, m, m)))
    lam = np.exp(rng.uniform(0, np.log(cond), (10, m)))
    lam[:, 0], lam[:, -1] = 1.0, cond
    x = (q * lam[:, None, :]) @ np.swapaxes(q, -1, -2)
    x = 0.5 * (x + np.swapaxes(x, -1, -2))
    ref = (q * np.log(lam)[:, None, :]) @ np.swapaxes(q, -1, -2)
    rel = np.abs(mf.logm(x) - ref).max() / np.abs(ref).max()
    assert rel < 1e-5
    base = spd(m, (10,), seed=4)
    back = mf.exp_map(base, mf.log_map(base, x))
    assert np.max(np.abs(back - x) / np.abs(x).max(axis=(-2, -1), keepdims=True)) < 1e-5


# --------------------------------------------------------------------------- Mandel


@given(cases)
def test_mandel_round_trip_and_norm(case):
    m, batch, seed = case
    s = sym(m, batch, seed)
    v = mf.vec(s)
    assert v.shape == batch + (m * (m + 1) // 2,)
    np.testing.assert_allclose(mf.mat(v), s, atol=1e-14)
    np.testing.assert_allclose(
        np.linalg.norm(v, axis=-1), np.linalg.norm(s, axis=(-2, -1)), rtol=1e-13
    )


def test_mandel_order():
    r2 = np.sqrt(2)
    np.testing.assert_allclose(mf.vec([[1.0, 2.0], [2.0, 3.0]]), [1.0, 3.0, 2 * r2])
    x = np.array([[11.0, 12.0, 13.0], [12.0, 22.0, 23.0], [13.0, 23.0, 33.0]])
    np.testing.assert_allclose(mf.vec(x), [11, 22, 33, r2 * 12, r2 * 23, r2 * 13])


def test_mat_rejects_bad_length():
    with pytest.raises(ValueError, match="m \\(m \\+ 1\\) / 2"):
        mf.mat(np.zeros(4))


# --------------------------------------------------------------------------- distances

METRICS = ("log_euclidean", "jbld", "affine_invariant")


@given(cases, st.sampled_from(METRICS))
def test_distances_symmetric_and_zero_on_equal(case, metric):
    m, batch, seed = case
    a, b = spd(m, batch, seed), spd(m, batch, seed + 1)
    np.testing.assert_allclose(mf.distance(a, b, metric), mf.distance(b, a, metric), rtol=1e-8)
    np.testing.assert_allclose(mf.distance(a, a, metric), 0.0, atol=1e-7)
    assert np.all(mf.distance(a, b, metric) > 0)


@given(cases, st.sampled_from(("log_euclidean", "affine_invariant")))
def test_triangle_inequality(case, metric):
    m, batch, seed = case
    a, b, c = spd(m, batch, seed), spd(m, batch, seed + 1), spd(m, batch, seed + 2)
    d = lambda x, y: mf.distance(x, y, metric)  # noqa: E731
    assert np.all(d(a, c) <= d(a, b) + d(b, c) + 1e-10)


@given(cases, st.sampled_from(("jbld", "affine_invariant")))
def test_congruence_invariance(case, metric):
    """AI distance and JBLD are invariant under A -> W A W^T for invertible W."""
    m, batch, seed = case
    a, b = spd(m, batch, seed), spd(m, batch, seed + 1)
    w = np.random.default_rng(seed).standard_normal((m, m)) + 2 * np.eye(m)
    wa, wb = w @ a @ w.T, w @ b @ w.T
    wa, wb = 0.5 * (wa + np.swapaxes(wa, -1, -2)), 0.5 * (wb + np.swapaxes(wb, -1, -2))
    np.testing.assert_allclose(
        mf.distance(wa, wb, metric), mf.distance(a, b, metric), rtol=1e-6, atol=1e-9
    )


@given(cases)
def test_log_euclidean_orthogonal_invariance(case):
    m, batch, seed = case
    a, b = spd(m, batch, seed), spd(m, batch, seed + 1)
    q, _ = np.linalg.qr(np.random.default_rng(seed).standard_normal((m, m)))
    qa, qb = q @ a @ q.T, q @ b @ q.T
    qa, qb = 0.5 * (qa + np.swapaxes(qa, -1, -2)), 0.5 * (qb + np.swapaxes(qb, -1, -2))
    np.testing.assert_allclose(mf.log_euclidean(qa, qb), mf.log_euclidean(a, b), rtol=1e-8)


@pytest.mark.parametrize("m", SIZES)
def test_distances_agree_with_pyriemann(m):
    a, b = spd(m, (6,), seed=11), spd(m, (6,), seed=12)
    ref_logdet = np.array([distance_logdet(x, y) for x, y in zip(a, b)])
    np.testing.assert_allclose(mf.jbld(a, b), ref_logdet**2, rtol=1e-8)
    ref_riemann = np.array([distance_riemann(x, y) for x, y in zip(a, b)])
    np.testing.assert_allclose(mf.affine_invariant(a, b), ref_riemann, rtol=1e-8)


def test_log_euclidean_against_scipy():
    a, b = spd(3, seed=1), spd(3, seed=2)
    ref = np.linalg.norm(scipy.linalg.logm(a).real - scipy.linalg.logm(b).real)
    assert mf.log_euclidean(a, b) == pytest.approx(ref, rel=1e-10)


def test_distance_rejects_unknown_metric():
    with pytest.raises(ValueError, match="metric must be one of"):
        mf.distance(np.eye(2), np.eye(2), "euclid")


# --------------------------------------------------------------------------- means


@pytest.mark.parametrize("m", SIZES)
def test_frechet_mean_agrees_with_pyriemann_and_is_stationary(m):
    x = mf.random_spd(m, 8, rng=m, cond=5.0)
    mean = mf.frechet_mean(x)
    np.testing.assert_allclose(mean, mean_riemann(x, tol=1e-12, maxiter=200), rtol=1e-7)
    np.testing.assert_allclose(mf.log_map(mean, x).sum(axis=0), 0.0, atol=1e-8)


def test_frechet_mean_of_commuting_matrices_is_geometric_mean():
    x = np.stack([np.diag([1.0, 4.0]), np.diag([4.0, 9.0])])
    np.testing.assert_allclose(mf.frechet_mean(x), np.diag([2.0, 6.0]), rtol=1e-10)
    # weighted geometric mean of each diagonal entry: a^(3/4) b^(1/4)
    w = mf.frechet_mean(x, weights=[3.0, 1.0])
    np.testing.assert_allclose(w, np.diag([4.0**0.25, 4.0**0.75 * 9.0**0.25]))


def test_frechet_mean_many_weight_rows_in_one_call():
    x = mf.random_spd(3, 10, rng=1, cond=5.0)
    weights = np.random.default_rng(2).uniform(size=(4, 10))
    means = mf.frechet_mean(x, weights)
    assert means.shape == (4, 3, 3)
    for k in range(4):
        np.testing.assert_allclose(means[k], mf.frechet_mean(x, weights[k]), rtol=1e-9)


def _whitened_svd(low, points):
    """``U, s`` with ``L^-1 R = U diag(s) V^T`` for ``low`` = L and R R^T = ``points``.

    ``s**2`` and ``U`` are the eigenpairs of the whitened ``L^-1 X L^-T``, resolved from
    Cholesky factors to ~eps sqrt(cond) relative; ``scipy.linalg.eigh(X, base)`` forms the
    whitened matrix and resolves its small eigenvalues only to ~eps cond (1e-4 at cond 1e12).
    """
    c = np.linalg.solve(low, np.linalg.cholesky(points))
    u, s, _ = np.linalg.svd(c)
    return u, s


def _independent_gradient(x, w, mean):
    """||sum_i w_i logm(L^-1 X_i L^-T)||_F with L L^T = mean, by Cholesky factors and SVDs."""
    u, s = _whitened_svd(np.linalg.cholesky(mean), x)
    return np.linalg.norm(np.einsum("n,nij,nj,nkj->ik", w, u, 2.0 * np.log(s), u))


def _two_sample_mean(a, b, t):
    """The weighted mean of two, the geodesic point A #_t B = L U diag(s^2t) U^T L^T."""
    low = np.linalg.cholesky(a)
    u, s = _whitened_svd(low, b)
    f = (low @ u) * s**t
    return f @ f.T


def _draw_weights(kind, n, rng):
    if kind == "none":
        return np.full(n, 1.0 / n)
    if kind == "uniform":
        w = rng.uniform(0.1, 1.0, n)
        return w / w.sum()
    # skewed: a few samples carry nearly all the weight, far ones 1e-4 or less
    return rng.dirichlet(0.2 * np.ones(n))


def _assert_converged(x, w, mean, info):
    assert info.converged
    tol = 1e-10 * max(1.0, float(info.rms_distance))
    assert info.grad_norm <= tol
    # the float64 rounding of M = F F^T alone moves the gradient by ~eps cond(M)
    assert _independent_gradient(x, w, mean) <= 10 * tol
    return tol


def test_frechet_mean_reproducer_converges_where_the_unit_step_diverged():
    x = mf.random_spd(2, 30, rng=np.random.default_rng(2), cond=1e3)
    mean, info = mf.frechet_mean(x, return_info=True)
    assert info.converged and info.grad_norm <= 1e-10 * max(1.0, info.rms_distance)
    assert _independent_gradient(x, np.full(30, 1 / 30), mean) < 1e-9
    reference = mean_riemann(x, tol=1e-12, maxiter=500)
    assert mf.affine_invariant(mean, reference) < 1e-8


@given(
    st.sampled_from(SIZES),
    st.sampled_from([1e6, 1e4, 1e2, 1.0]),
    st.sampled_from([2, 3, 7, 40, 1000]),
    st.sampled_from(["dirichlet", "uniform", "none"]),
    st.integers(0, 2**31 - 1),
)
@settings(max_examples=40)
def test_frechet_mean_converges_and_agrees_with_pyriemann(m, cond, n, weights, seed):
    rng = np.random.default_rng(seed)
    x = mf.random_spd(m, n, rng=rng, cond=cond)
    w = _draw_weights(weights, n, rng)
    mean, info = mf.frechet_mean(x, w, return_info=True)
    tol = _assert_converged(x, w, mean, info)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        reference = mean_riemann(x, tol=0.1 * tol, maxiter=200, sample_weight=w)
    # pyRiemann stops when its step size decays, and eigh of its whitened samples
    # limits its accuracy on skewed weights: compare only where it truly converged
    if _independent_gradient(x, w, reference) <= tol:
        assert mf.affine_invariant(mean, reference) < 1e-8
    if n == 2:
        assert mf.affine_invariant(mean, _two_sample_mean(x[0], x[1], w[1])) < 1e-9


# (m, n, seed) of Dirichlet(0.2) weights on cond-1e6 samples that never converged
# when eigh of the whitened samples (cond up to 1e12) set the accuracy: the cost
# was then noisy to ~1e-6 relative, every line-search step was refused, and the
# mean stopped up to 1e-3 away
SKEWED_FAILURES = [
    (3, 2, 20), (3, 2, 26), (6, 2, 6), (6, 2, 20), (3, 3, 22), (3, 3, 10),
    (3, 4, 2), (3, 5, 8), (6, 4, 18), (6, 5, 18),
]


@pytest.mark.parametrize("m, n, seed", SKEWED_FAILURES)
def test_frechet_mean_converges_on_skewed_weights_and_ill_conditioned_samples(m, n, seed):
    rng = np.random.default_rng(seed)
    x = mf.random_spd(m, n, rng=rng, cond=1e6)
    w = rng.dirichlet(0.2 * np.ones(n))
    mean, info = mf.frechet_mean(x, w, return_info=True)
    _assert_converged(x, w, mean, info)
    if n == 2:
        assert mf.affine_invariant(mean, _two_sample_mean(x[0], x[1], w[1])) < 1e-9


def test_frechet_mean_batched_weights_match_one_call_per_row():
    x = mf.random_spd(2, 50, rng=3, cond=1e4)
    weights = np.random.default_rng(4).uniform(size=(2, 3, 50))
    means, info = mf.frechet_mean(x, weights, return_info=True)
    assert means.shape == (2, 3, 2, 2) and info.converged.shape == (2, 3)
    assert np.all(info.converged)
    for index in np.ndindex(2, 3):
        assert mf.affine_invariant(means[index], mf.frechet_mean(x, weights[index])) < 1e-9


def test_frechet_mean_raises_or_flags_when_not_converged():
    x = mf.random_spd(2, 5, rng=0, cond=100.0)
    with pytest.raises(mf.ConvergenceError, match="max_iter=1"):
        mf.frechet_mean(x, max_iter=1)
    mean, info = mf.frechet_mean(x, max_iter=1, return_info=True)
    assert not info.converged and info.n_iter == 1 and mf.is_spd(mean)


@pytest.mark.parametrize("max_iter", ["x", 0, 2.5, True])
def test_frechet_mean_rejects_bad_max_iter(max_iter):
    with pytest.raises(ValueError, match="max_iter must be an integer"):
        mf.frechet_mean(spd(2, (3,)), max_iter=max_iter)


@pytest.mark.parametrize(
    "weights, match",
    [([1.0, -1.0, 1.0], "non-negative"), ([0.0, 0.0, 0.0], "positive sum"), ([1.0], "shape")],
)
def test_frechet_mean_rejects_bad_weights(weights, match):
    with pytest.raises(ValueError, match=match):
        mf.frechet_mean(spd(2, (3,)), weights)


# --------------------------------------------------------------------------- validation


def test_check_spd_accepts_and_returns_float64():
    x = mf.check_spd([[2, 0], [0, 1]], "stiffness")
    assert x.dtype == np.float64


@pytest.mark.parametrize(
    "bad, match",
    [
        (np.ones((2, 3)), r"stiffness must have shape \(\.\.\., m, m\)"),
        (np.array([[1.0, np.nan], [np.nan, 1.0]]), "finite"),
        (np.array([[1.0, 0.5], [0.0, 1.0]]), "symmetric"),
        (np.stack([np.eye(2), np.diag([1.0, -2.0])]), r"smallest eigenvalue -2 at index 1"),
        (np.zeros((0, 0)), "m >= 1"),
    ],
)
def test_check_spd_errors_name_argument_and_problem(bad, match):
    with pytest.raises(ValueError, match=match):
        mf.check_spd(bad, "stiffness")


def test_not_pd_error_gives_multi_index_and_remedy():
    x = spd(2, (2, 3))
    x[1, 2] = np.diag([1.0, -1.0])
    with pytest.raises(ValueError, match=r"index \(1, 2\).*project_spd"):
        mf.check_spd(x, "X")


def test_symmetry_tolerance_is_relative_to_scale():
    big = np.diag([1e6, 1e6]) + np.array([[0.0, 1e-4], [0.0, 0.0]])
    assert mf.is_spd(big)
    small = np.diag([1e-6, 1e-6]) + np.array([[0.0, 1e-10], [0.0, 0.0]])
    assert not mf.is_spd(small)


def test_is_spd_per_matrix():
    x = np.stack([np.eye(3), -np.eye(3), np.full((3, 3), np.nan)])
    np.testing.assert_array_equal(mf.is_spd(x), [True, False, False])


@pytest.mark.parametrize(
    "fn, args",
    [
        (mf.log_map, (np.eye(2), -np.eye(2))),
        (mf.log_map, (np.diag([1.0, -1.0]), np.eye(2))),
        (mf.exp_map, (np.diag([1.0, 0.0]), np.eye(2))),
        (mf.transport, (np.eye(3), -np.eye(3), np.eye(3))),
        (mf.log_euclidean, (np.eye(2), -np.eye(2))),
        (mf.jbld, (np.eye(2), -np.eye(2))),
        (mf.affine_invariant, (-np.eye(2), np.eye(2))),
        (mf.logm, (-np.eye(3),)),
        (mf.sqrtm, (np.diag([1.0, -1.0, 1.0]),)),
    ],
)
def test_functions_reject_non_spd(fn, args):
    with pytest.raises(ValueError, match="positive definite"):
        fn(*args)


def test_jbld_rejects_negative_definite_pair_with_positive_determinant():
    """-I has det 1 in 2x2: a determinant-sign check alone would accept it."""
    with pytest.raises(ValueError, match="b must be symmetric positive definite"):
        mf.jbld(np.eye(2), -np.eye(2))


@pytest.mark.parametrize(
    "fn, args, match",
    [
        (mf.log_map, (np.eye(2), np.eye(3)), "same size"),
        (mf.exp_map, (np.eye(2)[None].repeat(3, 0), np.zeros((2, 2, 2))), "broadcastable"),
        (mf.transport, (np.eye(2), np.eye(2), np.array([[0.0, 1.0], [0.0, 0.0]])), "tangent"),
        (mf.geodesic, (np.eye(2), np.eye(2), np.nan), "t must be finite"),
        (mf.expm, (np.array([[0.0, np.inf], [np.inf, 0.0]]),), "finite"),
    ],
)
def test_functions_reject_bad_shapes_and_values(fn, args, match):
    with pytest.raises(ValueError, match=match):
        fn(*args)


def test_metrics_never_clip_silently():
    """A matrix with a tiny negative eigenvalue is an error, not a projected input."""
    a = np.diag([1.0, -1e-12])
    with pytest.raises(ValueError, match="smallest eigenvalue"):
        mf.log_euclidean(a, np.eye(2))


def test_project_spd_floors_eigenvalues():
    x = np.array([[1.0, 2.0], [2.0, 1.0]])  # eigenvalues 3 and -1
    p = mf.project_spd(x, min_eig=1e-3)
    np.testing.assert_allclose(np.linalg.eigvalsh(p), [1e-3, 3.0], rtol=1e-12)
    assert mf.is_spd(p)
    with pytest.raises(ValueError, match="min_eig"):
        mf.project_spd(x, min_eig=0.0)


# --------------------------------------------------------------------------- random


def test_random_spd_is_seeded_with_exact_condition_number():
    a = mf.random_spd(6, (4,), rng=7, cond=1e3)
    b = mf.random_spd(6, (4,), rng=7, cond=1e3)
    np.testing.assert_array_equal(a, b)
    w = np.linalg.eigvalsh(a)
    np.testing.assert_allclose(w[:, -1] / w[:, 0], 1e3, rtol=1e-9)
    assert np.all(mf.is_spd(a))
    assert mf.random_spd(2).shape == (2, 2)


@pytest.mark.parametrize("kwargs", [{"m": 0}, {"m": 2, "cond": 0.5}, {"m": 2, "scale": -1.0}])
def test_random_spd_rejects_bad_arguments(kwargs):
    with pytest.raises(ValueError):
        mf.random_spd(**kwargs)


# --------------------------------------------------------------------------- ill-conditioned pairs


def _norm_at_longdouble(base, u):
    """sqrt(tr(B^-1 U B^-1 U)) of 2x2 matrices in extended precision (reference)."""
    b, u = base.astype(np.longdouble), u.astype(np.longdouble)
    det = b[0, 0] * b[1, 1] - b[0, 1] * b[1, 0]
    inv = np.array([[b[1, 1], -b[0, 1]], [-b[1, 0], b[0, 0]]], dtype=np.longdouble) / det
    p = inv @ u
    return np.sqrt(np.trace(p @ p))


@given(st.integers(0, 2**31 - 1), st.sampled_from([1e6, 1e10]))
@settings(max_examples=40)
def test_2x2_transport_is_an_isometry_between_ill_conditioned_ends(seed, cond):
    rng = np.random.default_rng(seed)
    a = mf.random_spd(2, rng=rng, cond=cond)
    b = mf.random_spd(2, rng=rng, cond=cond)
    v = sym(2, seed=seed)
    v = a @ v @ a
    v = 0.5 * (v + v.T)
    moved = mf.transport(a, b, v)
    ratio = _norm_at_longdouble(b, moved) / _norm_at_longdouble(a, v)
    assert abs(float(ratio) - 1.0) <= 1e-6


@given(st.sampled_from(SIZES), st.integers(0, 2**31 - 1))
@settings(max_examples=30)
def test_pairs_that_pass_check_spd_are_never_refused_later(m, seed):
    # cond 1e10 at both ends: the whitened matrix has cond up to 1e20
    rng = np.random.default_rng(seed)
    a = mf.check_spd(mf.random_spd(m, rng=rng, cond=1e10))
    b = mf.check_spd(mf.random_spd(m, rng=rng, cond=1e10))
    tangent = mf.log_map(a, b)
    assert np.all(np.isfinite(tangent))
    assert np.isfinite(mf.affine_invariant(a, b))
    assert mf.is_spd(mf.geodesic(a, b, 0.3))
    assert np.all(np.isfinite(mf.transport(a, b, tangent)))
    # (at cond 1e20 the whitened samples of m >= 3 carry ~1e-4 of rounding, so the
    # mean need not reach tol; it must still be a valid SPD iterate)
    mean, _ = mf.frechet_mean(np.stack([a, b]), return_info=True)
    assert mf.is_spd(mean)


def test_ill_conditioned_reproducer_of_the_indefinite_whitened_matrix():
    refused = 0
    for seed in range(100):
        rng = np.random.default_rng(seed)
        a = mf.random_spd(2, rng=rng, cond=1e10)
        b = mf.random_spd(2, rng=rng, cond=1e10)
        try:
            mf.log_map(a, b)
            mf.affine_invariant(a, b)
        except ValueError:
            refused += 1
    assert refused == 0


def _exact_2x2_distance(a, b):
    """d_AI of 2x2 matrices from the exact pencil det(B - l A) = 0 in 60-digit decimals."""
    getcontext().prec = 60
    a11, a12, a22 = (Fraction(float(v)) for v in (a[0, 0], a[0, 1], a[1, 1]))
    b11, b12, b22 = (Fraction(float(v)) for v in (b[0, 0], b[0, 1], b[1, 1]))
    det_a, det_b = a11 * a22 - a12 * a12, b11 * b22 - b12 * b12
    p = a11 * b22 + a22 * b11 - 2 * a12 * b12

    def dec(q):
        return Decimal(q.numerator) / Decimal(q.denominator)

    root = (dec(p * p - 4 * det_a * det_b)).sqrt()
    hi = (dec(p) + root) / (2 * dec(det_a))
    lo = dec(det_b) / (dec(det_a) * hi)
    return float((hi.ln() ** 2 + lo.ln() ** 2).sqrt())


@given(st.integers(0, 2**31 - 1), st.sampled_from([1e2, 1e8, 1e12]))
@settings(max_examples=20)
def test_2x2_affine_invariant_distance_matches_generalized_eigenvalues(seed, cond):
    rng = np.random.default_rng(seed)
    a = mf.random_spd(2, rng=rng, cond=cond)
    b = mf.random_spd(2, rng=rng, cond=cond)
    assert mf.affine_invariant(a, b) == pytest.approx(_exact_2x2_distance(a, b), rel=1e-12)


def _reference_distance(a, b):
    """d_AI from the singular values of L_a^-1 L_b (Cholesky factors; s**2 = eig(a^-1 b))."""
    _, s = _whitened_svd(np.linalg.cholesky(a), b)
    return np.sqrt(np.sum((2.0 * np.log(s)) ** 2, axis=-1))


def test_affine_invariant_reproducer_is_symmetric_at_cond_1e6():
    a, b = mf.random_spd(3, 2, rng=4, cond=1e6)  # d(a, b) was 18.749814, d(b, a) 18.749839
    d_ab, d_ba = float(mf.affine_invariant(a, b)), float(mf.affine_invariant(b, a))
    assert d_ab == pytest.approx(d_ba, rel=1e-9)
    assert d_ab == pytest.approx(_reference_distance(a, b), rel=1e-9)
    # scipy's generalized eigh forms the whitened matrix: ~1e-8 relative here
    lam = scipy.linalg.eigh(a, b, eigvals_only=True)
    assert d_ab == pytest.approx(np.sqrt(np.sum(np.log(lam) ** 2)), rel=1e-7)


@given(st.sampled_from(SIZES), st.sampled_from([1e6, 1e3, 10.0]), st.integers(0, 2**31 - 1))
@settings(max_examples=30)
def test_affine_invariant_is_symmetric_and_matches_generalized_eigenvalues(m, cond, seed):
    rng = np.random.default_rng(seed)
    a, b = mf.random_spd(m, 2, rng=rng, cond=cond)
    d_ab, d_ba = float(mf.affine_invariant(a, b)), float(mf.affine_invariant(b, a))
    assert d_ab == pytest.approx(d_ba, rel=1e-9)
    assert d_ab == pytest.approx(_reference_distance(a, b), rel=1e-9)
    if cond <= 1e3:  # where forming the whitened matrix, as scipy does, loses nothing
        lam = scipy.linalg.eigh(a, b, eigvals_only=True)
        assert d_ab == pytest.approx(np.sqrt(np.sum(np.log(lam) ** 2)), rel=1e-11)


@given(st.sampled_from(SIZES), st.integers(0, 2**31 - 1))
@settings(max_examples=20)
def test_log_map_of_an_ill_conditioned_pair_matches_the_cholesky_svd_reference(m, seed):
    a, b = mf.random_spd(m, 2, rng=np.random.default_rng(seed), cond=1e6)
    low = np.linalg.cholesky(a)  # Log_A(B) = L logm(L^-1 B L^-T) L^T for any L L^T = A
    u, s = _whitened_svd(low, b)
    reference = low @ (u * (2.0 * np.log(s))) @ u.T @ low.T
    error = np.linalg.norm(mf.log_map(a, b) - reference) / np.linalg.norm(reference)
    assert error < 1e-9


# --------------------------------------------------------------------------- overflow


def test_sqrtm_near_the_float64_limit():
    x = 1e308 * np.array([[1.0, 0.5], [0.5, 1.0]])
    root = mf.sqrtm(x)
    np.testing.assert_allclose(root, 1e154 * mf.sqrtm([[1.0, 0.5], [0.5, 1.0]]), rtol=1e-14)
    np.testing.assert_allclose(mf.sqrtm(1e308 * np.eye(3)), 1e154 * np.eye(3), rtol=1e-14)


@pytest.mark.parametrize("m", SIZES)
def test_affine_invariant_distance_across_the_float64_range(m):
    expected = np.sqrt(m) * 600 * np.log(10.0)
    assert mf.affine_invariant(1e-300 * np.eye(m), 1e300 * np.eye(m)) == pytest.approx(
        expected, rel=1e-12
    )
    assert mf.log_euclidean(1e-300 * np.eye(m), 1e300 * np.eye(m)) == pytest.approx(expected)


@given(st.sampled_from(SIZES), st.integers(-300, 300), st.integers(-300, 300), st.integers(0, 99))
@settings(max_examples=25)
def test_scaled_inputs_give_the_scaled_results(m, ea, eb, seed):
    a0, b0 = spd(m, seed=seed), spd(m, seed=seed + 1)
    sa, sb = 10.0**ea, 10.0**eb
    a, b = sa * a0, sb * b0
    shift = np.log(sb / sa) if abs(ea - eb) < 300 else (eb - ea) * np.log(10.0)
    np.testing.assert_allclose(
        mf.logm(a), mf.logm(a0) + ea * np.log(10.0) * np.eye(m), atol=1e-11 * (1 + abs(ea))
    )
    np.testing.assert_allclose(
        mf.log_map(a, b) / sa, mf.log_map(a0, b0) + shift * a0, atol=1e-9 * (1 + abs(shift))
    )
    assert np.all(np.isfinite(mf.sqrtm(a))) and np.all(np.isfinite(mf.invsqrtm(a)))
    d = np.sqrt(np.sum((np.log(scipy.linalg.eigh(b0, a0, eigvals_only=True)) + shift) ** 2))
    assert mf.affine_invariant(a, b) == pytest.approx(d, rel=1e-9)


@pytest.mark.parametrize(
    "call",
    [
        lambda: mf.expm(800.0 * np.eye(2)),
        lambda: mf.expm(800.0 * np.eye(3)),
        lambda: mf.expm(-800.0 * np.eye(2)),
        lambda: mf.exp_map(np.eye(2), 800.0 * np.eye(2)),
        lambda: mf.exp_map(np.eye(3), 800.0 * np.eye(3)),
        lambda: mf.powm(1e300 * np.eye(2), 2.0),
        lambda: mf.powm(1e-300 * np.eye(3), -2.0),
    ],
)
def test_overflowing_results_raise_instead_of_returning_inf(call):
    with pytest.raises(ValueError, match="overflows"):
        call()


@pytest.mark.parametrize("p", [np.nan, np.inf, -np.inf, "a", "2", None, 1j, True])
def test_powm_refuses_non_finite_or_non_real_exponents(p):
    with pytest.raises(ValueError, match="p must be a finite real number"):
        mf.powm(np.eye(2), p)


def test_powm_of_a_large_matrix_to_a_small_power_stays_finite():
    np.testing.assert_allclose(mf.powm(1e300 * np.eye(2), 0.5), 1e150 * np.eye(2), rtol=1e-13)


@pytest.mark.parametrize("m", SIZES)
def test_random_spd_at_the_largest_condition_number_is_always_spd(m):
    x = mf.random_spd(m, 3000, rng=0, cond=mf.MAX_RANDOM_COND)
    assert np.all(mf.is_spd(x))
    assert np.all(np.linalg.eigvalsh(x)[:, 0] > 0)


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"cond": 1e20}, r"cond must be in \[1, 1e\+14\]; found 1e\+20; use a number"),
        ({"cond": 0.5}, r"cond must be in \[1, 1e\+14\]; found 0.5"),
        ({"cond": np.inf}, r"cond must be a finite real number; found inf .*\[1, 1e\+14\]"),
        ({"cond": "10"}, r"cond must be a finite real number; found '10' \(str\)"),
        ({"cond": 1e10, "scale": 1e300}, "overflows"),
        ({"scale": np.inf}, "scale must be a finite number"),
    ],
)
def test_random_spd_refuses_unrepresentable_draws(kwargs, match):
    with pytest.raises(ValueError, match=match):
        mf.random_spd(2, 3, rng=0, **kwargs)


def test_random_spd_refuses_a_bool_size():
    with pytest.raises(ValueError, match="m must be an integer"):
        mf.random_spd(True)


# --------------------------------------------------------------------------- complex input

COMPLEX = np.array([[2.0, 1j], [-1j, 2.0]])
COMPLEX_CALLS = [
    lambda z: mf.is_spd(z),
    lambda z: mf.check_spd(z),
    lambda z: mf.check_symmetric(z),
    lambda z: mf.sqrtm(z),
    lambda z: mf.invsqrtm(z),
    lambda z: mf.logm(z),
    lambda z: mf.expm(z),
    lambda z: mf.powm(z, 2.0),
    lambda z: mf.log_map(np.eye(2), z),
    lambda z: mf.log_map(z, np.eye(2)),
    lambda z: mf.exp_map(np.eye(2), z),
    lambda z: mf.transport(np.eye(2), np.eye(2), z),
    lambda z: mf.geodesic(np.eye(2), z, 0.5),
    lambda z: mf.vec(z),
    lambda z: mf.log_euclidean(z, np.eye(2)),
    lambda z: mf.jbld(np.eye(2), z),
    lambda z: mf.affine_invariant(z, np.eye(2)),
    lambda z: mf.frechet_mean(z[None]),
    lambda z: mf.frechet_mean(np.stack([np.eye(2)] * 2), weights=[1.0, 1j]),
    lambda z: mf.project_spd(z),
    lambda z: mf.congruence_matrix(z),
    lambda z: mf.mat(np.array([1.0, 1.0, 1j])),
]


@pytest.mark.parametrize("call", COMPLEX_CALLS)
def test_complex_input_is_refused_not_cut_to_its_real_part(call):
    with pytest.raises(ValueError, match="must be an array of real numbers"):
        call(COMPLEX)


@pytest.mark.parametrize("rtol", [np.nan, -1.0, "a"])
def test_symmetry_tolerance_is_validated(rtol):
    with pytest.raises(ValueError, match="rtol must be a finite number"):
        mf.is_spd(np.eye(2), rtol=rtol)
    with pytest.raises(ValueError, match="rtol must be a finite number"):
        mf.check_spd(np.eye(2), rtol=rtol)
