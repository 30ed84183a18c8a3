"""Tests of spd_envs.mass_spring_damper: exact integration, API, rewards, errors."""

import math
import warnings

import gymnasium as gym
import numpy as np
import pytest
import scipy.linalg
from gymnasium.utils.env_checker import check_env

import spd_envs
from spd_envs import MassSpringDamperEnv
from spd_envs.manifold import log_euclidean, sqrtm
from spd_envs.mass_spring_damper import msd_step, zoh_modal_coefficients
from spd_envs.mass_spring_damper.forces import ArrayForce

ENV_ID = "spd_envs/MassSpringDamper-v0"


def rotation(theta):
    c, s = math.cos(theta), math.sin(theta)
    return np.array([[c, -s], [s, c]])


def mode_solution(x0, v0, omega, zeta, t):
    """Textbook free response of x'' + 2 zeta omega x' + omega^2 x = 0."""
    if zeta < 1:
        wd = omega * math.sqrt(1 - zeta**2)
        return np.exp(-zeta * omega * t) * (
            x0 * np.cos(wd * t) + (v0 + zeta * omega * x0) / wd * np.sin(wd * t)
        )
    if zeta == 1:
        return (x0 + (v0 + omega * x0) * t) * np.exp(-omega * t)
    root = math.sqrt(zeta**2 - 1)
    r1, r2 = -omega * (zeta - root), -omega * (zeta + root)
    c1 = (v0 - r2 * x0) / (r1 - r2)
    return c1 * np.exp(r1 * t) + (x0 - c1) * np.exp(r2 * t)


@pytest.mark.parametrize("zeta", [0.2, 1.0, 3.0])
@pytest.mark.parametrize("mass", [1.0, 2.5])
def test_constant_stiffness_episode_matches_the_analytic_solution(zeta, mass):
    lam = np.array([400.0, 100.0])
    r = rotation(0.4)
    k = r @ np.diag(lam) @ r.T
    x0, v0 = np.array([0.05, -0.02]), np.array([0.3, 0.1])
    env = MassSpringDamperEnv(force="none", mass=mass, damping_ratio=zeta)
    env.reset(seed=0, options={"position": x0, "velocity": v0})
    positions = [env.step(k)[0][:2] for _ in range(150)]
    t = 0.01 * np.arange(1, 151)
    modal0, modalv0 = r.T @ x0, r.T @ v0  # columns of r are the eigenvectors
    modes = [
        mode_solution(modal0[i], modalv0[i], math.sqrt(lam[i] / mass), zeta, t) for i in range(2)
    ]
    expected = (r @ np.stack(modes)).T
    assert np.allclose(positions, expected, rtol=0, atol=1e-13)


def test_constant_force_converges_to_the_static_deflection_along_the_solution():
    k = np.array([[300.0, 80.0], [80.0, 150.0]])
    f = np.array([5.0, -3.0])
    env = MassSpringDamperEnv(force=ArrayForce(np.tile(f, (400, 1))), rest_position=[1.0, 2.0])
    env.reset(seed=0)
    for _ in range(400):
        obs, *_ = env.step(k)
    assert np.allclose(obs[:2], [1.0, 2.0] + np.linalg.solve(k, f), atol=1e-9)
    # and the whole path is the matrix-exponential solution of the affine system
    a = np.block([[np.zeros((2, 2)), np.eye(2)], [-k, -2 * sqrtm(k)]])
    env.reset(seed=0)
    e_static = np.linalg.solve(k, f)
    for step in range(1, 60):
        obs, *_ = env.step(k)
        state = scipy.linalg.expm(a * 0.01 * step) @ np.concatenate([-e_static, np.zeros(2)])
        assert np.allclose(obs[:2] - [1.0, 2.0], e_static + state[:2], atol=1e-12)


def reference_coefficients(omega2, decay, h):
    """Van Loan: expm of the augmented 3x3 system of one mode."""
    z = np.array([[0.0, 1.0, 0.0], [-omega2, -2.0 * decay, 1.0], [0.0, 0.0, 0.0]])
    big = scipy.linalg.expm(z * h)
    return big[0, 0], big[0, 1], big[1, 0], big[1, 1], big[0, 2], big[1, 2]


@pytest.mark.parametrize(
    "zeta",
    [0.0, 0.5, 1.0 - 1e-7, 1.0 - 1e-12, 1.0, 1.0 + 1e-12, 1.0 + 1e-7, 2.0, 50.0, 1e4],
)
@pytest.mark.parametrize("omega2", [10.0, 400.0, 1000.0])
def test_modal_coefficients_in_every_damping_regime(zeta, omega2):
    decay = zeta * math.sqrt(omega2)
    got = [float(c[0]) for c in zoh_modal_coefficients([omega2], [decay], 0.01)]
    ref = reference_coefficients(omega2, decay, 0.01)
    scales = [1.0, 0.01, omega2 * 0.01, 1.0, 0.01**2, 0.01]
    for g, r, s in zip(got, ref, scales):
        assert abs(g - r) <= 1e-12 * s + 1e-13 * abs(r)


def test_modal_coefficients_are_continuous_through_critical_damping():
    omega2, h = 100.0, 0.01
    at = np.array(zoh_modal_coefficients([omega2], [10.0], h))
    for eps in (1e-8, 1e-12):
        below = np.array(zoh_modal_coefficients([omega2], [10.0 * (1 - eps)], h))
        above = np.array(zoh_modal_coefficients([omega2], [10.0 * (1 + eps)], h))
        assert np.allclose(below, at, rtol=1e-6 * eps / 1e-8 + 1e-14, atol=1e-15)
        assert np.allclose(above, at, rtol=1e-6 * eps / 1e-8 + 1e-14, atol=1e-15)


def test_strongly_overdamped_mode_neither_overflows_nor_cancels():
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        coefficients = zoh_modal_coefficients([1.0], [1e6], 1.0)
    p11, _, _, p22, _, _ = (float(c[0]) for c in coefficients)
    # poles r1 = -a + sqrt(a^2 - 1) ~ -5e-7 (computed without cancellation), r2 ~ -2e6
    r1 = -1.0 / (1e6 + math.sqrt(1e12 - 1.0))
    r2 = -1e6 - math.sqrt(1e12 - 1.0)
    assert math.isclose(p11, r2 * math.exp(r1) / (r2 - r1), rel_tol=1e-12)
    assert abs(p22 - r1 * math.exp(r1) / (r1 - r2)) < 1e-15


def test_fixed_damping_paths_agree():
    k = np.array([[300.0, 80.0], [80.0, 150.0]])
    args = dict(displacement=[0.05, -0.02], velocity=[0.3, 0.1], force=[2.0, 1.0], dt=0.01)
    tied = msd_step(k, **args, mass=2.0)
    full = msd_step(k, **args, mass=2.0, damping=2.0 * math.sqrt(2.0) * sqrtm(k))
    assert np.allclose(tied, full, atol=1e-14)
    scalar = msd_step(k, **args, damping=7.0)
    matrix = msd_step(k, **args, damping=np.diag([7.0, 7.0 + 1e-300]))
    assert np.allclose(scalar, matrix, atol=1e-14)


@pytest.mark.parametrize(
    "kwargs, words",
    [
        (dict(damping=np.array([[1.0, 2.0], [0.0, 1.0]])), "symmetric"),
        (dict(damping=np.diag([1.0, -1.0])), "semi-definite"),
        (dict(damping=-1.0), "damping"),
        (dict(mass=0.0), "mass"),
        (dict(dt=-0.1), "dt"),
    ],
)
def test_msd_step_validates(kwargs, words):
    args = dict(displacement=[0.0, 0.0], velocity=[0.0, 0.0], force=[0.0, 0.0], dt=0.01)
    args.update(kwargs)
    with pytest.raises(ValueError, match=words):
        msd_step(100.0 * np.eye(2), **args)


def test_fixed_damping_env_uses_the_given_matrix():
    d = np.array([[20.0, 5.0], [5.0, 30.0]])
    env = MassSpringDamperEnv(damping=d, force="none")
    env.reset(seed=0, options={"velocity": [1.0, 0.0]})
    k = np.diag([400.0, 100.0])
    obs, *_ = env.step(k)
    a = np.block([[np.zeros((2, 2)), np.eye(2)], [-k, -d]])
    ref = scipy.linalg.expm(a * 0.01) @ np.array([0.0, 0.0, 1.0, 0.0])
    assert np.allclose(obs[:4], ref, atol=1e-14)
    assert np.array_equal(env.damping_matrix(k), d)


def test_tied_damping_matrix_is_critical():
    env = MassSpringDamperEnv(mass=2.0)
    k = np.array([[300.0, 80.0], [80.0, 150.0]])
    assert np.allclose(env.damping_matrix(k), 2.0 * math.sqrt(2.0) * sqrtm(k))


def test_observation_layout_reset_and_truncation():
    env = MassSpringDamperEnv(horizon=5, rest_position=[0.1, -0.2])
    obs, info = env.reset(seed=4)
    assert obs.shape == (7,) and obs.dtype == np.float64
    assert np.array_equal(obs[:2], [0.1, -0.2]) and np.array_equal(obs[2:4], [0.0, 0.0])
    assert np.array_equal(obs[4:6], env.forces[0]) and obs[6] == 0.0 and info == {"time": 0.0}
    k = 200.0 * np.eye(2)
    for step in range(1, 6):
        obs, reward, terminated, truncated, info = env.step(k)
        assert obs[6] == step / 5 and np.array_equal(obs[4:6], env.forces[step])
        assert np.array_equal(obs[:2], env.position) and np.array_equal(obs[2:4], env.velocity)
        assert not terminated and truncated == (step == 5)
        assert math.isclose(info["time"], 0.01 * step)
    with pytest.raises(RuntimeError, match="reset"):
        env.step(k)
    assert env.observation_space.contains(env.reset(seed=0)[0])


def test_same_seed_same_episode_and_different_seed_different_forces():
    def episode(seed):
        env = gym.make(ENV_ID)
        env.action_space.seed(11)
        obs, _ = env.reset(seed=seed)
        out = [obs]
        for _ in range(50):
            obs, reward, _, _, info = env.step(env.action_space.sample())
            out.append(np.concatenate([obs, [reward, info["energy_injected"]]]))
        return np.concatenate(out)

    assert np.array_equal(episode(5), episode(5))
    assert not np.allclose(episode(5), episode(6))


def test_energy_injected_by_a_stiffness_change():
    env = MassSpringDamperEnv(force="none")
    env.reset(seed=0, options={"position": [0.04, 0.03]})
    k1 = np.diag([400.0, 100.0])
    r = rotation(0.5)
    k2 = r @ k1 @ r.T
    assert env.step(k1)[4]["energy_injected"] == 0.0
    e = env.position
    info = env.step(k2)[4]
    assert math.isclose(info["energy_injected"], 0.5 * e @ (k2 - k1) @ e, rel_tol=1e-12)
    assert env.step(k2)[4]["energy_injected"] == 0.0


def test_impedance_reward_and_info():
    env = MassSpringDamperEnv(position_scale=0.1, stiffness_weight=2.0, rest_position=[1.0, 0.0])
    env.reset(seed=1)
    k = np.array([[300.0, 80.0], [80.0, 150.0]])
    obs, reward, _, _, info = env.step(k)
    err = np.linalg.norm(obs[:2] - [1.0, 0.0])
    cost = 2.0 * np.trace(k) / (2 * 1000.0)
    assert math.isclose(info["tracking_error"], err, rel_tol=1e-12)
    assert math.isclose(info["stiffness_cost"], cost, rel_tol=1e-12)
    assert math.isclose(reward, -(err**2 / 0.01 + cost), rel_tol=1e-12)
    assert "reference_distance" not in info


@pytest.mark.parametrize("dim", [2, 3])
def test_reference_reward_is_minus_the_log_euclidean_distance(dim):
    space = spd_envs.SPDSpace(dim, 10.0, 1000.0, seed=0)
    reference = np.array([space.sample() for _ in range(6)])
    env = MassSpringDamperEnv(dim=dim, reference=reference)
    assert env.horizon == 6
    env.reset(seed=0)
    for k in range(6):
        action = space.sample()
        _, reward, _, truncated, info = env.step(action)
        d = float(log_euclidean(action, reference[k]))
        assert math.isclose(info["reference_distance"], d, rel_tol=1e-9, abs_tol=1e-12)
        assert reward == info["reward_reference"] == -info["reference_distance"]
        assert "reward_impedance" in info
    assert truncated


def test_reference_accepts_a_demonstration_and_checks_its_length():
    demo = spd_envs.demos.rotating_stiffness(n_samples=10)
    env = MassSpringDamperEnv(reference=demo)
    env.reset(seed=0)
    assert env.step(demo.X[0])[1] == pytest.approx(0.0, abs=1e-12)
    with pytest.raises(ValueError, match="at least horizon = 20"):
        MassSpringDamperEnv(reference=demo, horizon=20)
    with pytest.raises(ValueError, match="shape"):
        MassSpringDamperEnv(dim=3, reference=demo)


@pytest.mark.parametrize(
    "action, words",
    [
        (np.eye(3), r"\(2, 2\) stiffness matrix; found shape \(3, 3\)"),
        (np.ones(4), "shape"),
        (np.array([[100.0, np.nan], [np.nan, 100.0]]), "finite"),
        (np.array([[100.0, 10.0], [20.0, 100.0]]), "symmetric"),
        (np.array([[100.0, 0.0], [0.0, -5.0]]), "positive definite"),
        (np.diag([100.0, 5000.0]), "eigenvalues in"),
        ([[100.0, 0.0], [0.0, 1.0]], "eigenvalues in"),
    ],
)
def test_bad_actions_raise_with_the_reason(action, words):
    env = gym.make(ENV_ID)
    env.reset(seed=0)
    with pytest.raises(ValueError, match=words):
        env.step(action)


def test_list_and_float32_actions_are_accepted():
    env = MassSpringDamperEnv()
    env.reset(seed=0)
    a = env.step([[300.0, 10.0], [10.0, 200.0]])[0]
    env.reset(seed=0)
    b = env.step(np.array([[300.0, 10.0], [10.0, 200.0]], dtype=np.float32))[0]
    assert np.allclose(a, b, rtol=1e-12, atol=1e-16)


@pytest.mark.parametrize(
    "kwargs, words",
    [
        (dict(dim=0), "dim"),
        (dict(dt=0.0), "dt"),
        (dict(horizon=0), "horizon"),
        (dict(min_stiffness=-1.0), "min_eig"),
        (dict(rest_position=[0.0]), "rest_position"),
        (dict(force="gusts"), "force must be one of"),
        (dict(force=np.zeros((10, 2))), "at least horizon"),
        (dict(render_mode="human"), "render_mode"),
        (dict(position_scale=0.0), "position_scale"),
    ],
)
def test_bad_constructor_arguments(kwargs, words):
    with pytest.raises(ValueError, match=words):
        MassSpringDamperEnv(**kwargs)


def test_bad_reset_options():
    env = MassSpringDamperEnv()
    with pytest.raises(ValueError, match="unknown keys"):
        env.reset(options={"stiffness": 1.0})
    with pytest.raises(ValueError, match="position"):
        env.reset(options={"position": [np.nan, 0.0]})


@pytest.mark.parametrize("kwargs", [{}, {"dim": 3}, {"dim": 1}, {"damping": 5.0}])
def test_check_env_passes_without_warnings(kwargs):
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_env(gym.make(ENV_ID, **kwargs).unwrapped)
        check_env(gym.make(ENV_ID, render_mode="rgb_array", **kwargs).unwrapped)


def test_make_with_and_without_import_and_time_limit():
    env = gym.make("spd_envs:" + ENV_ID)
    assert isinstance(env.unwrapped, MassSpringDamperEnv)
    # the environment truncates by itself at its horizon: no TimeLimit to override horizon=
    assert env.spec.max_episode_steps is None
    env.reset(seed=0)
    k = 200.0 * np.eye(2)
    truncations = [env.step(k)[3] for _ in range(400)]
    assert truncations[-1] and not any(truncations[:-1])


def test_make_vec_steps_four_envs():
    envs = gym.make_vec(ENV_ID, num_envs=4)
    obs, _ = envs.reset(seed=0)
    assert obs.shape == (4, 7)
    assert not np.allclose(obs[0, 4:6], obs[1, 4:6])  # each sub-env has its own forces
    obs, reward, terminated, truncated, info = envs.step(envs.action_space.sample())
    assert obs.shape == (4, 7) and reward.shape == (4,) and info["energy_injected"].shape == (4,)
    obs2, reward2, *_ = envs.step(np.stack([200.0 * np.eye(2)] * 4))
    assert np.all(np.isfinite(obs2)) and reward2.shape == (4,)
    envs.close()


def test_render_rgb_array():
    env = gym.make(ENV_ID, render_mode="rgb_array", horizon=30, max_episode_steps=30)
    env.reset(seed=0)
    for _ in range(30):
        env.step(np.diag([400.0, 100.0]))
    image = env.render()
    assert image.dtype == np.uint8 and image.ndim == 3 and image.shape[2] == 3
    assert image.min() < 100 < 200 < image.max()  # something is drawn on a light background
    raw = MassSpringDamperEnv()
    raw.reset(seed=0)
    with pytest.warns(UserWarning, match="render_mode"):
        assert raw.render() is None


def test_stiffness_property():
    env = MassSpringDamperEnv()
    env.reset(seed=0)
    assert env.stiffness is None
    k = np.array([[300.0, 80.0], [80.0, 150.0]])
    env.step(k)
    assert np.allclose(env.stiffness, k, rtol=1e-13)


def test_complex_actions_and_options_are_refused():
    env = MassSpringDamperEnv()
    env.reset(seed=0)
    with pytest.raises(ValueError, match="must be an array of real numbers"):
        env.step(np.array([[200.0, 1j], [-1j, 200.0]]))
    with pytest.raises(ValueError, match="must be an array of real numbers"):
        env.step(200.0 * np.eye(2) + 0j)
    with pytest.raises(ValueError, match=r"options\['position'\] must be an array of real"):
        env.reset(options={"position": np.array([0.0, 1j])})
    with pytest.raises(ValueError, match="must be an array of real numbers"):
        MassSpringDamperEnv(reference=np.stack([200.0 * np.eye(2) + 0j] * 400))


@pytest.mark.parametrize("action, match", [
    (np.diag([1e308, 1e308]), "must have eigenvalues in"),
    (np.array([["100", "0"], ["0", "100"]]), "found strings"),
])
def test_step_refuses_overflowing_and_string_actions(action, match):
    # before: diag(1e308, 1e308) was contained and gave NaN observations and rewards
    env = MassSpringDamperEnv()
    env.reset(seed=0)
    with pytest.raises(ValueError, match=match):
        env.step(action)
    obs, reward, *_ = env.step(100.0 * np.eye(2))
    assert np.all(np.isfinite(obs)) and np.isfinite(reward)
