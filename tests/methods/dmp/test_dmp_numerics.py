"""Tests of the SPD-DMP numerics against the public geometry of spd_envs.manifold."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from methods.dmp import numerics as nx
from spd_envs import manifold as mf
from spd_envs.geometry import kernels, spd2
from spd_envs.mass_spring_damper.demos import rotating_stiffness

SIZES = [2, 3, 6]


def _curve(m: int, n: int = 60, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """A smooth SPD curve: a geodesic wiggled by a rotation, sampled on n times."""
    rng = np.random.default_rng(seed)
    a = mf.random_spd(m, rng=rng, cond=5.0)
    b = mf.random_spd(m, rng=rng, cond=5.0)
    t = np.linspace(0.0, 1.0, n)
    path = mf.geodesic(a, b, 0.5 - 0.5 * np.cos(np.pi * t))
    angle = 0.3 * np.sin(np.pi * t)
    rot = np.broadcast_to(np.eye(m), (n, m, m)).copy()
    rot[:, 0, 0] = rot[:, 1, 1] = np.cos(angle)
    rot[:, 0, 1], rot[:, 1, 0] = -np.sin(angle), np.sin(angle)
    x = rot @ path @ np.swapaxes(rot, -1, -2)
    return t, 0.5 * (x + np.swapaxes(x, -1, -2))


# --------------------------------------------------------------------- canonical system


def test_phase_is_the_exact_exponential():
    t = np.array([1.0, 2.0, 3.0])
    x = nx.phase(t, tau=2.0, alpha_x=3.0, t0=1.0)
    np.testing.assert_allclose(x, [1.0, np.exp(-1.5), np.exp(-3.0)], rtol=1e-15)


def test_phase_solves_the_canonical_system():
    # tau dx/dt = -alpha_x x, checked by a fine central difference
    t = np.linspace(0.0, 1.0, 10001)
    x = nx.phase(t, tau=0.7, alpha_x=4.0)
    dxdt = np.gradient(x, t)
    np.testing.assert_allclose(0.7 * dxdt[1:-1], -4.0 * x[1:-1], rtol=1e-6)


def test_forcing_features_are_the_plain_formula_to_the_bit():
    """The exponentials left at 0 where they underflow change no bit."""
    centers, widths = nx.rbf_basis(50, 4.0)
    x = np.concatenate([nx.phase(np.linspace(0, 4, 400), tau=4.0, alpha_x=4.0),
                        np.geomspace(1e-8, 1.0, 300)])
    psi = -widths * (x[:, None] - centers) ** 2
    psi = np.exp(psi - psi.max(axis=-1, keepdims=True))
    expected = psi * (x[:, None] / psi.sum(axis=-1, keepdims=True))
    features = nx.forcing_features(x, centers, widths)
    assert (features[:400] == 0.0).mean() > 0.2  # the skipped exponentials are many
    np.testing.assert_array_equal(features, expected)
    assert np.all(np.exp(np.linspace(-1000.0, nx._EXP_ZERO, 10001)) == 0.0)
    assert np.isnan(nx.forcing_features(np.array([np.nan]), centers, widths)).all()


def test_rbf_basis_follows_the_paper():
    centers, widths = nx.rbf_basis(5, 2.0)
    expected = np.exp(-2.0 * np.arange(5) / 4)
    np.testing.assert_allclose(centers, expected, rtol=1e-15)
    np.testing.assert_allclose(widths[:-1], 1.0 / np.diff(expected) ** 2, rtol=1e-14)
    assert widths[-1] == widths[-2]


def test_forcing_features_are_normalized_and_scaled_by_the_phase():
    centers, widths = nx.rbf_basis(30, 4.0)
    x = np.geomspace(1e-6, 1.0, 200)
    phi = nx.forcing_features(x, centers, widths)
    assert phi.shape == (200, 30)
    assert np.all(phi >= 0)
    np.testing.assert_allclose(phi.sum(axis=1), x, rtol=1e-12)


def test_forcing_features_match_the_unshifted_formula():
    centers, widths = nx.rbf_basis(10, 3.0)
    x = np.linspace(0.05, 1.0, 17)
    psi = np.exp(-widths * (x[:, None] - centers) ** 2)
    expected = psi / psi.sum(axis=1, keepdims=True) * x[:, None]
    np.testing.assert_allclose(
        nx.forcing_features(x, centers, widths), expected, rtol=1e-12, atol=1e-300
    )


# --------------------------------------------------------------------- regression


def test_ridge_weights_without_regularization_is_least_squares():
    rng = np.random.default_rng(1)
    phi = rng.standard_normal((80, 7))
    f = rng.standard_normal((80, 3))
    expected = np.linalg.lstsq(phi, f, rcond=None)[0]
    np.testing.assert_allclose(nx.ridge_weights(phi, f, 0.0), expected, rtol=1e-10, atol=1e-12)


def test_ridge_weights_shrink_with_regularization():
    rng = np.random.default_rng(2)
    phi = rng.standard_normal((50, 6))
    f = rng.standard_normal((50, 2))
    small = np.linalg.norm(nx.ridge_weights(phi, f, 1e-8))
    large = np.linalg.norm(nx.ridge_weights(phi, f, 100.0))
    assert large < 0.5 * small


def test_ridge_weights_are_equivariant_under_a_change_of_coordinates():
    # the reason whitened and paper coordinates give the same forcing term
    # (docs/conventions.md, "Whitened tangent coordinates")
    rng = np.random.default_rng(3)
    phi = rng.random((60, 8))
    f = rng.standard_normal((60, 3))
    a = rng.standard_normal((3, 3)) + 3 * np.eye(3)
    w = nx.ridge_weights(phi, f, 1e-3)
    np.testing.assert_allclose(nx.ridge_weights(phi, f @ a.T, 1e-3), w @ a.T, rtol=1e-10)


# --------------------------------------------------------------------- frame


@pytest.mark.parametrize("m", SIZES)
def test_frame_round_trip(m):
    rng = np.random.default_rng(m)
    base = mf.random_spd(m, rng=rng, cond=20.0)
    x = mf.random_spd(m, (4,), rng=rng)
    y = nx.to_frame(x, mf.invsqrtm(base))
    np.testing.assert_allclose(nx.to_frame(base, mf.invsqrtm(base)), np.eye(m), atol=1e-12)
    np.testing.assert_allclose(nx.from_frame(y, mf.sqrtm(base)), x, rtol=1e-10, atol=1e-12)


@pytest.mark.parametrize("m", SIZES)
def test_congruence_matrix_of_the_root_maps_whitened_to_paper_coordinates(m):
    rng = np.random.default_rng(10 + m)
    base = mf.random_spd(m, rng=rng, cond=20.0)
    v = mf.logm(mf.random_spd(m, rng=rng))
    whitened = mf.vec(mf.invsqrtm(base) @ v @ mf.invsqrtm(base))
    a = mf.congruence_matrix(mf.sqrtm(base))
    np.testing.assert_allclose(a @ whitened, mf.vec(v), rtol=1e-10, atol=1e-10)


@pytest.mark.parametrize("m", SIZES)
def test_goal_terms_are_the_papers_transported_log(m):
    # vec(B_{X->X1}(Log_X(g))) of eq. (12), whitened at X1
    rng = np.random.default_rng(20 + m)
    base, goal = mf.random_spd(m, (2,), rng=rng, cond=8.0)
    x = mf.random_spd(m, (5,), rng=rng, cond=8.0)
    paper = mf.transport(x, base, mf.log_map(x, goal))
    w = mf.invsqrtm(base)
    expected = mf.vec(w @ paper @ w)
    got = nx.goal_terms(nx.to_frame(x, w), nx.to_frame(goal, w))
    np.testing.assert_allclose(got, expected, rtol=1e-9, atol=1e-10)


@pytest.mark.parametrize("m", SIZES)
def test_frame_velocities_are_transported_logs(m):
    _, x = _curve(m, 8, seed=m)
    base = x[0]
    paper = mf.transport(x[:-1], base, mf.log_map(x[:-1], x[1:]))
    w = mf.invsqrtm(base)
    got = nx.frame_velocities(nx.to_frame(x, w))
    np.testing.assert_allclose(got, w @ paper @ w, rtol=1e-9, atol=1e-10)


# --------------------------------------------------------------------- integration


@pytest.mark.parametrize("m", SIZES)
def test_integration_step_is_the_papers_exp_map_step(m):
    # X' = Exp_X(B_{X1->X}(mat(z')) dt / tau) with z' from eq. (12)
    rng = np.random.default_rng(30 + m)
    n = m * (m + 1) // 2
    base, goal = mf.random_spd(m, (2,), rng=rng, cond=8.0)
    x = mf.random_spd(m, (3,), rng=rng, cond=8.0)
    z = rng.standard_normal((3, n))
    forcing = rng.standard_normal(n)
    s, alpha_z, beta_z = 0.01, 25.0, 6.25
    a = mf.congruence_matrix(mf.sqrtm(base))
    # the paper's coordinates: vectors of T_X1 and their Mandel vectors
    goal_term = mf.vec(mf.transport(x, base, mf.log_map(x, goal)))
    z_paper = z @ a.T
    z_next = z_paper + s * (alpha_z * (beta_z * goal_term - z_paper) + a @ forcing)
    expected = mf.exp_map(x, mf.transport(base, x, mf.mat(z_next)) * s)

    w = mf.invsqrtm(base)
    y_next, zf_next = nx.integration_step(
        nx.to_frame(x, w), z, nx.to_frame(goal, w), forcing, s, alpha_z, beta_z
    )
    np.testing.assert_allclose(zf_next @ a.T, z_next, rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(
        nx.from_frame(y_next, mf.sqrtm(base)), expected, rtol=1e-9, atol=1e-10
    )


@pytest.mark.parametrize("m", SIZES)
def test_targets_consistent_with_the_integrator_reproduce_exactly(m):
    # consistent differences (docs/conventions.md, "Discretization"): with the
    # forcing term equal to its targets, the rollout is the demo
    t, x = _curve(m)
    w = mf.invsqrtm(x[0])
    y = nx.to_frame(x, w)
    tau = t[-1] - t[0]
    f = nx.forcing_targets(y, t, y[-1], tau=tau, alpha_z=25.0, beta_z=6.25)
    out, _ = nx.rollout(y[0], y[-1][None], f, np.diff(t) / tau, 25.0, 6.25)
    np.testing.assert_allclose(out, y, rtol=1e-9, atol=1e-9)


def test_targets_reproduce_exactly_on_a_non_uniform_grid():
    demo = rotating_stiffness(n_samples=50)
    t = np.sort(np.random.default_rng(4).uniform(0, 2, 50))
    t[0] = 0.0
    y = nx.to_frame(demo.X, mf.invsqrtm(demo.X[0]))
    f = nx.forcing_targets(y, t, y[-1], tau=2.0, alpha_z=64.0, beta_z=16.0)
    out, _ = nx.rollout(y[0], y[-1][None], f, np.diff(t) / 2.0, 64.0, 16.0)
    np.testing.assert_allclose(out, y, rtol=1e-9, atol=1e-9)


def test_scalar_2x2_rollout_equals_the_vectorized_step():
    rng = np.random.default_rng(5)
    y0 = mf.random_spd(2, rng=rng, cond=4.0)
    goals = mf.random_spd(2, (20,), rng=rng, cond=4.0)
    forcing = 10 * rng.standard_normal((20, 3))
    s = np.full(20, 0.01)
    scalar, z_scalar = nx.rollout(y0, goals, forcing, s, 30.0, 7.5)
    batched, z_batched = nx.rollout(y0[None], goals[:, None], forcing, s, 30.0, 7.5)
    np.testing.assert_allclose(scalar, batched[0], rtol=1e-12, atol=1e-13)
    np.testing.assert_allclose(z_scalar, z_batched[0], rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize("m", SIZES)
def test_rollout_without_forcing_converges_to_the_goal(m):
    # the linear part is critically damped: from any start, X -> g, z -> 0
    rng = np.random.default_rng(40 + m)
    n = m * (m + 1) // 2
    starts = mf.random_spd(m, (8,), rng=rng, cond=50.0, scale=0.1)
    goal = mf.random_spd(m, rng=rng, cond=50.0, scale=10.0)
    k = 1500
    out, z = nx.rollout(
        starts, goal[None], np.zeros((k, n)), np.full(k, 0.005), 25.0, 6.25
    )
    assert np.all(mf.affine_invariant(out[:, -1], goal) < 1e-6)
    assert np.all(np.abs(z) < 1e-5)
    assert np.all(mf.is_spd(out))


@pytest.mark.parametrize("m, batch", [(2, ()), (2, (2,)), (3, ())])
def test_rollout_raises_when_the_integration_overflows(m, batch):
    n = m * (m + 1) // 2
    y0 = np.broadcast_to(np.eye(m), batch + (m, m))
    forcing = np.full((3, n), 1e6)
    with pytest.raises(ValueError, match="overflowed"):
        nx.rollout(y0, np.eye(m)[None], forcing, np.full(3, 10.0), 1.0, 1.0)


# --------------------------------------------------------------------- goal filter


@pytest.mark.parametrize("m", [2, 3])
def test_goal_filter_fractions_follow_the_exp_map_recursion(m):
    # g <- Exp_g(c Log_g(g_new)) step by step with the public functions
    # (docs/conventions.md, "Goal filter")
    rng = np.random.default_rng(50 + m)
    g, g_new = mf.random_spd(m, (2,), rng=rng, cond=10.0)
    c = np.full(12, 0.2)
    expected = []
    current = g
    for cl in c:
        current = mf.exp_map(current, cl * mf.log_map(current, g_new))
        expected.append(current)
    got = kernels.geodesic_at(kernels.geodesic_factors(g, g_new), nx.goal_filter_fractions(c))
    np.testing.assert_allclose(got, np.array(expected), rtol=1e-9, atol=1e-10)


def test_blocked_gram_equals_the_product():
    phi = np.random.default_rng(7).random((1001, 40))
    np.testing.assert_allclose(nx._gram(phi), phi.T @ phi, rtol=1e-12)
    targets = np.random.default_rng(8).standard_normal((1001, 3))
    np.testing.assert_allclose(nx._gram(phi, targets), phi.T @ targets, rtol=1e-12, atol=1e-12)


def test_blocked_matmul_equals_the_product():
    """Large enough for several row blocks (8000 * 50 * 3 > 262,143)."""
    rng = np.random.default_rng(9)
    a, w = rng.random((8000, 50)), rng.standard_normal((50, 3))
    assert len(nx._block_rows(8000, 50, 3)) > 1
    np.testing.assert_allclose(nx.blocked_matmul(a, w), a @ w, rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize("ratio", [0.25, 0.1, 1.0])
def test_max_stable_step_is_the_spectral_radius_bound(ratio):
    """Below the bound the linear Euler step contracts; above it, it grows.

    Checked on the eigenvalues of the step matrix of the scalar system
    z' = z + s (alpha (beta (g - y) - z)), y' = y + s z', built independently.
    """
    alpha = 64.0
    beta = ratio * alpha

    def radius(s):
        step = np.array([[1.0 - s * alpha, -s * alpha * beta], [0.0, 1.0]])
        move = np.array([[1.0, 0.0], [s, 1.0]])
        return np.abs(np.linalg.eigvals(move @ step)).max()

    bound = nx.max_stable_step(alpha, beta)
    assert radius(0.99 * bound) < 1.0 < radius(1.01 * bound)
    if ratio == 0.25:
        assert bound * alpha == pytest.approx(4.0 * (np.sqrt(2.0) - 1.0))


def test_rollout_batch_of_one_equals_unbatched():
    t, x = _curve(2, n=50, seed=3)
    y0, goal = x[0], x[-1]
    forcing = np.random.default_rng(4).standard_normal((49, 3))
    s = np.diff(t)
    y, z = nx.rollout(y0, goal[None], forcing, s, 25.0, 6.25)
    yb, zb = nx.rollout(y0[None], goal[None, None], forcing, s, 25.0, 6.25)
    assert yb.shape == (1,) + y.shape and zb.shape == (1, 3)
    np.testing.assert_allclose(yb[0], y, rtol=1e-12)
    np.testing.assert_allclose(zb[0], z, rtol=1e-12)


@pytest.mark.parametrize("m", [2, 3])
def test_single_step_equals_one_rollout_step(m):
    rng = np.random.default_rng(60 + m)
    n = m * (m + 1) // 2
    y, goal = mf.random_spd(m, (2,), rng=rng, cond=4.0)
    z, forcing = rng.standard_normal((2, n))
    y1, z1 = nx.single_step(y, z, goal, forcing, 0.02, 25.0, 6.25)
    ys, zr = nx.rollout(y, goal[None], forcing[None], np.array([0.02]), 25.0, 6.25, z0=z)
    np.testing.assert_array_equal(y1, ys[-1])
    np.testing.assert_array_equal(z1, zr)
    expected, _ = nx.integration_step(y, z, goal, forcing, 0.02, 25.0, 6.25)
    np.testing.assert_allclose(y1, expected, rtol=1e-12)


def test_scalar_2x2_rollout_handles_isotropic_matrices():
    # r = 0 branches: Y, M = Y^-1/2 G Y^-1/2 and the step all multiples of I
    y0, goal = 2.0 * np.eye(2), 3.0 * np.eye(2)
    forcing = np.tile([1.0, 1.0, 0.0], (30, 1))
    s = np.full(30, 0.02)
    scalar, _ = nx.rollout(y0, goal[None], forcing, s, 25.0, 6.25)
    batched, _ = nx.rollout(y0[None], goal[None, None], forcing, s, 25.0, 6.25)
    np.testing.assert_allclose(scalar, batched[0], rtol=1e-12)
    np.testing.assert_allclose(scalar[:, 0, 1], 0.0, atol=1e-15)
    # leaving an isotropic start towards an anisotropic goal
    goal = np.diag([4.0, 1.0])
    scalar, _ = nx.rollout(np.eye(2), goal[None], np.zeros((30, 3)), s, 25.0, 6.25)
    batched, _ = nx.rollout(np.eye(2)[None], goal[None, None], np.zeros((30, 3)), s, 25.0, 6.25)
    np.testing.assert_allclose(scalar, batched[0], rtol=1e-12)


@settings(derandomize=True, deadline=None, max_examples=40)
@given(
    seed=st.integers(0, 2**31 - 1),
    m=st.sampled_from([2, 3]),
    cond=st.floats(1.0, 100.0),
    s=st.floats(1e-4, 0.01),
)
def test_scalar_and_vectorized_kernels_agree_on_random_input(seed, m, cond, s):
    # s * alpha_z <= 0.4: the regime where explicit Euler is stable
    rng = np.random.default_rng(seed)
    n = m * (m + 1) // 2
    y0 = mf.random_spd(m, rng=rng, cond=cond)
    goals = mf.random_spd(m, (5,), rng=rng, cond=cond)
    forcing = rng.standard_normal((5, n))
    steps = np.full(5, s)
    single, z_single = nx.rollout(y0, goals, forcing, steps, 40.0, 10.0)
    batched, z_batched = nx.rollout(y0[None], goals[:, None], forcing, steps, 40.0, 10.0)
    scale = np.abs(single).max()
    np.testing.assert_allclose(single, batched[0], rtol=1e-8, atol=1e-11 * scale)
    assert np.all(mf.is_spd(single))


def test_batched_2x2_kernel_equals_the_scalar_kernel():
    """The array form of the 2x2 step gives each rollout of the scalar form."""
    rng = np.random.default_rng(12)
    y0 = spd2.pauli(mf.random_spd(2, 4, rng=rng, cond=3.0))
    goals = spd2.pauli(mf.random_spd(2, (30, 4), rng=rng, cond=3.0))
    forcing = rng.standard_normal((30, 3))
    z0 = rng.standard_normal((4, 3))
    s = np.full(30, 0.01)
    y, z = nx._rollout2_batched(y0, goals, forcing, s, 25.0, 6.25, z0)
    for b in range(4):
        ys, zs = nx._rollout2(
            y0[b].tolist(), goals[:, b].tolist(), forcing.tolist(), s.tolist(), 25.0, 6.25,
            z0[b].tolist(),
        )
        np.testing.assert_allclose(y[b], np.array(ys), rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(z[b], zs, rtol=1e-12, atol=1e-12)


def test_scalar_2x2_loop_is_the_step_kernel_to_the_last_bit():
    """The written-out scalar loop runs _step_pauli's operations in its order."""
    rng = np.random.default_rng(13)
    y0 = spd2.pauli(mf.random_spd(2, rng=rng, cond=30.0, scale=50.0)).tolist()
    goals = spd2.pauli(mf.random_spd(2, 60, rng=rng, cond=30.0, scale=50.0)).tolist()
    forcing = (50.0 * rng.standard_normal((60, 3))).tolist()
    z0 = rng.standard_normal(3).tolist()
    s = np.full(60, 0.01).tolist()
    goals[7] = [goals[7][0], 0.0, 0.0]  # an isotropic goal and state: the r = 0 branches
    y, z = tuple(y0), tuple(z0)
    expected = [y]
    for g, f, sl in zip(goals, forcing, s):
        y, z = nx._step_pauli(y, z, g, f, sl, 25.0, 25.0 * 6.25, spd2.ScalarOps)
        expected.append(y)
    states, z_end = nx._rollout2(y0, goals, forcing, s, 25.0, 6.25, z0)
    assert states == expected
    assert z_end == z
    iso, _ = nx._rollout2([3.0, 0.0, 0.0], [[3.0, 0.0, 0.0]], [[0.0, 0.0, 0.0]], [0.01],
                          25.0, 6.25)
    ref, _ = nx._step_pauli((3.0, 0.0, 0.0), (0.0, 0.0, 0.0), (3.0, 0.0, 0.0),
                            (0.0, 0.0, 0.0), 0.01, 25.0, 25.0 * 6.25, spd2.ScalarOps)
    assert iso[-1] == ref


def test_batched_2x2_rollout_reports_divergence():
    t, x = _curve(2, n=20, seed=5)
    forcing = np.zeros((19, 3))
    goals = np.stack([x[-1], x[0]])[None]
    with pytest.raises(ValueError, match="overflowed"):
        nx.rollout(np.stack([x[0], x[0]]), goals, forcing, np.full(19, 0.5), 64.0, 16.0)


def test_multi_demonstration_fit_takes_the_converged_frechet_mean_of_the_starts():
    # the starts of the frechet_mean reproducer: the unit Gauss-Newton step diverged here
    from methods import SPDDMP
    from spd_envs import Demonstration

    starts = mf.random_spd(2, 30, rng=np.random.default_rng(2), cond=1e3)
    t = np.linspace(0.0, 1.0, 20)
    goal = 300.0 * np.eye(2)
    demos = [Demonstration(t, mf.geodesic(x0, goal, t)) for x0 in starts]
    dmp = SPDDMP().fit(demos)
    gradient = mf.log_map(dmp.start_, starts).mean(axis=0)
    root_inv = mf.invsqrtm(dmp.start_)
    assert np.linalg.norm(root_inv @ gradient @ root_inv) < 1e-9
