"""Policy search on SPD-DMP: parameter vector, batched rollouts, PI^BB and CMA-ES."""

import shutil

import numpy as np
import pytest

from methods.dmp import SPDDMP
from methods.dmp.policy_search import (
    DMPParameters,
    cma_search,
    evaluate_profiles,
    pibb,
    soft_clip,
)
from spd_envs import MassSpringDamperEnv, demos
from spd_envs.manifold import affine_invariant


@pytest.fixture(scope="module")
def params():
    dmp = SPDDMP(n_basis=15).fit(demos.rotating_stiffness())
    return DMPParameters(dmp, bounds=(10.0, 1000.0))


def test_theta0_reproduces_the_imitated_dmp(params):
    ref = params.dmp.reproduce()
    unbounded = DMPParameters(params.dmp)
    np.testing.assert_allclose(unbounded.rollout(unbounded.theta0), ref, rtol=1e-13, atol=1e-10)
    # the bounded map leaves a profile far from the bounds as it is
    np.testing.assert_allclose(params.rollout(params.theta0), ref, rtol=1e-8)


def test_population_rollout_matches_one_dmp_per_member(params):
    rng = np.random.default_rng(0)
    thetas = params.theta0 + 0.3 * rng.standard_normal((4, params.size))
    batch = params.rollout(thetas)
    for theta, profile in zip(thetas, batch):
        fitted = DMPParameters(params.to_dmp(theta))
        one = fitted.rollout(fitted.theta0)
        np.testing.assert_allclose(params.bound(one), profile, rtol=1e-7)
        np.testing.assert_allclose(params.to_dmp(theta).reproduce(), one, rtol=1e-7)


@pytest.mark.skipif(not any(shutil.which(c) for c in ("cc", "gcc", "clang")),
                    reason="no C compiler")
def test_population_rollout_is_the_same_with_either_kernel(params, monkeypatch):
    rng = np.random.default_rng(2)
    thetas = params.theta0 + 0.3 * rng.standard_normal((5, params.size))
    profiles = []
    for kernel in ("c", "python"):
        monkeypatch.setenv("SPD_DMP_KERNEL", kernel)
        profiles.append(params.rollout(thetas))
    scale = np.abs(profiles[1]).max()
    np.testing.assert_allclose(profiles[0], profiles[1], rtol=1e-12, atol=1e-12 * scale)


def test_outputs_are_spd_within_the_bounds_for_large_perturbations(params):
    rng = np.random.default_rng(1)
    thetas = params.theta0 + 3.0 * rng.standard_normal((6, params.size))
    profiles = params.rollout(thetas)
    w = np.linalg.eigvalsh(profiles)
    # round-off of V diag(w) V^T at the bounds, which the action space accepts
    assert w.min() >= 10.0 * (1 - 1e-12) and w.max() <= 1000.0 * (1 + 1e-12)
    assert w.min() < 11.0 or w.max() > 900.0  # the perturbations did reach a bound
    space = MassSpringDamperEnv().action_space
    assert all(space.contains(k) for k in profiles.reshape(-1, 2, 2))


def test_one_exploration_scale_fits_every_basis(params):
    # a unit change of any one weight moves the log-profile by O(1) where it is active
    base = params.rollout(params.theta0)
    thetas = params.theta0 + np.eye(params.size)
    shifts = affine_invariant(params.rollout(thetas), base[None]).max(axis=1)
    # within a factor 2 of each other, every basis and every coordinate
    assert 0.2 < shifts.min() and shifts.max() < 2.0 * shifts.min()


def test_soft_clip_is_increasing_identity_inside():
    u = np.linspace(-2.0, 3.0, 2001)
    out = soft_clip(u, -1.0, 2.0, 0.05)
    assert np.all(np.diff(out) > 0) and out.min() > -1.0 and out.max() < 2.0
    far = soft_clip(np.array([-1e3, 1e3]), -1.0, 2.0, 0.05)
    np.testing.assert_array_equal(far, [-1.0, 2.0])
    inside = (u > -0.5) & (u < 1.5)
    np.testing.assert_allclose(out[inside], u[inside], atol=1e-4)


def _quadratic(target):
    return lambda thetas: -np.sum((thetas - target) ** 2, axis=1)


def test_pibb_improves_a_quadratic_and_is_seeded():
    target = np.linspace(-1, 1, 12)
    res = pibb(_quadratic(target), np.zeros(12), sigma=0.5, iterations=60, seed=3)
    assert -np.sum((res.theta - target) ** 2) > 0.2 * res.returns[0]
    again = pibb(_quadratic(target), np.zeros(12), sigma=0.5, iterations=60, seed=3)
    np.testing.assert_array_equal(res.theta, again.theta)
    assert res.evaluations == 60 * 11 and res.returns.shape == (60,)


def test_cma_search_improves_a_quadratic():
    pytest.importorskip("cma")
    target = np.linspace(-1, 1, 12)
    res = cma_search(_quadratic(target), np.zeros(12), sigma=0.5, iterations=40, seed=3)
    assert -np.sum((res.theta - target) ** 2) > 0.2 * res.returns[0]


def test_evaluate_profiles_matches_single_episodes(params):
    profile = params.rollout(params.theta0)
    out = evaluate_profiles(np.stack([profile, profile]), [5, 6])
    for j, seed in enumerate([5, 6]):
        env = MassSpringDamperEnv()
        env.reset(seed=seed)
        total = sum(env.step(k)[1] for k in profile)
        np.testing.assert_allclose(out["returns"][:, j], total, rtol=1e-10)
    assert out["steps"] == 2 * 2 * 400


def test_bad_input(params):
    with pytest.raises(ValueError, match="theta must have shape"):
        params.rollout(np.zeros(3))
    with pytest.raises(ValueError, match="sigma"):
        pibb(_quadratic(np.zeros(2)), np.zeros(2), sigma=0.0)
    with pytest.raises(ValueError, match="finite returns"):
        pibb(lambda t: np.full(len(t), np.nan), np.zeros(2), iterations=1)
    with pytest.raises(ValueError, match="fitted SPDDMP"):
        DMPParameters(object())


@pytest.mark.parametrize("kwargs, match", [
    ({"h": np.nan}, "h must be"),
    ({"h": -1.0}, "h must be"),
    ({"decay": np.nan}, "decay must be"),
    ({"decay": 1.5}, "decay must be"),
    ({"min_sigma": np.nan}, "min_sigma must be"),
    ({"population": 1e20}, "population must be an integer"),
    ({"population": 10**9, "iterations": 10}, "GiB"),
])
def test_pibb_refuses_bad_parameters_naming_them(kwargs, match):
    # before: NaN h, decay or min_sigma gave a NaN theta silently
    with pytest.raises(ValueError, match=match):
        pibb(_quadratic(np.zeros(2)), np.zeros(2), iterations=kwargs.pop("iterations", 2),
             **kwargs)


def test_nan_returns_are_named_as_nan():
    # before: "found shape (11,)" for returns of the right shape holding NaN
    with pytest.raises(ValueError, match="must be finite; found 11 NaN or inf entries"):
        pibb(lambda t: np.full(len(t), np.nan), np.zeros(2), iterations=1)


def test_cma_population_is_refused_before_any_work():
    pytest.importorskip("cma")
    with pytest.raises(ValueError, match="population must be an integer"):
        cma_search(_quadratic(np.zeros(2)), np.zeros(2), population=1e20, iterations=1)
    with pytest.raises(ValueError, match="GiB"):
        cma_search(_quadratic(np.zeros(2)), np.zeros(2), population=10**9, iterations=1)
