"""Tests of spd_envs.wrappers: TangentAction and ProjectAction."""

import itertools
import math
import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from spd_envs import MassSpringDamperEnv, SPDSpace
from spd_envs.manifold import exp_map, mat, sqrtm
from spd_envs.wrappers import ProjectAction, SpectralAction, TangentAction, safe_tangent_scale

ENV_ID = "spd_envs/MassSpringDamper-v0"
PROFILE = settings(derandomize=True, deadline=None, max_examples=60)
# check_env always emits this notice for a wrapped env; every other warning is an error.
UNWRAPPED_NOTICE = ".*is different from the unwrapped version"


def corners(n):
    return [np.array(c, dtype=float) for c in itertools.product((-1.0, 1.0), repeat=n)]


@pytest.mark.parametrize("dim", [2, 3])
def test_every_box_corner_is_a_valid_stiffness(dim):
    env = TangentAction(MassSpringDamperEnv(dim=dim))
    space = env.env.action_space
    n = dim * (dim + 1) // 2
    assert env.action_space.shape == (n,)
    extremes = []
    for a in corners(n):
        k = env.action(a)
        assert space.contains(k)
        extremes.append(np.linalg.eigvalsh(k)[[0, -1]])
    extremes = np.array(extremes)
    # the default base and scale reach the bounds at the all-ones corners
    assert math.isclose(extremes[:, 0].min(), 10.0, rel_tol=1e-9)
    assert math.isclose(extremes[:, 1].max(), 1000.0, rel_tol=1e-9)


@given(a=arrays(np.float64, 3, elements=st.floats(-1.0, 1.0)))
@PROFILE
def test_action_is_the_exp_map_at_the_base(a):
    base = np.array([[120.0, 30.0], [30.0, 80.0]])
    env = TangentAction(MassSpringDamperEnv(), base=base)
    root = sqrtm(base)
    expected = exp_map(base, root @ mat(env.scale * a) @ root)
    got = env.action(a)
    assert np.allclose(got, expected, rtol=1e-12, atol=1e-10)
    assert env.env.action_space.contains(got)
    assert np.allclose(env.reverse_action(got), a, atol=1e-9)


def test_three_dof_matches_the_exp_map_and_inverts():
    env = TangentAction(MassSpringDamperEnv(dim=3))
    rng = np.random.default_rng(0)
    for a in rng.uniform(-1.0, 1.0, (10, 6)):
        k = env.action(a)
        assert np.allclose(k, exp_map(env.base, env.base @ mat(env.scale * a)), rtol=1e-12)
        assert np.allclose(env.reverse_action(k), a, atol=1e-10)


def test_zero_action_is_the_base():
    env = TangentAction(MassSpringDamperEnv())
    assert np.allclose(env.action(np.zeros(3)), 100.0 * np.eye(2))


def test_safe_scale_formula():
    s = safe_tangent_scale(100.0 * np.eye(2), 10.0, 1000.0)
    assert math.isclose(s, math.log(10.0) / (1 + 1 / math.sqrt(2)))
    with pytest.raises(ValueError, match="strictly inside"):
        safe_tangent_scale(np.diag([10.0, 100.0]), 10.0, 1000.0)


@pytest.mark.parametrize(
    "action, words",
    [
        (np.zeros(4), "shape"),
        (np.array([0.0, np.nan, 0.0]), "finite"),
        (np.array([0.0, 1.5, 0.0]), r"\[-1, 1\]"),
    ],
)
def test_bad_box_actions_raise(action, words):
    env = TangentAction(MassSpringDamperEnv())
    env.reset(seed=0)
    with pytest.raises(ValueError, match=words):
        env.step(action)


@pytest.mark.parametrize(
    "kwargs, words",
    [
        (dict(scale=10.0), "at most"),
        (dict(scale=-1.0), "scale"),
        (dict(base=np.diag([5.0, 100.0])), "strictly inside"),
        (dict(base=np.array([[100.0, 0.0], [0.0, -1.0]])), "positive definite"),
    ],
)
def test_bad_wrapper_arguments(kwargs, words):
    with pytest.raises(ValueError, match=words):
        TangentAction(MassSpringDamperEnv(), **kwargs)


def test_wrappers_need_an_spd_action_space():
    with pytest.raises(ValueError, match="SPDSpace"):
        TangentAction(gym.make("Pendulum-v1"))
    with pytest.raises(ValueError, match="SPDSpace"):
        ProjectAction(gym.make("Pendulum-v1"))


@pytest.mark.parametrize("dim", [2, 3])
def test_check_env_on_the_tangent_wrapped_env(dim):
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        warnings.filterwarnings("ignore", message=UNWRAPPED_NOTICE)
        check_env(TangentAction(gym.make(ENV_ID, dim=dim).unwrapped))
        check_env(TangentAction(gym.make(ENV_ID, render_mode="rgb_array").unwrapped))


def test_tangent_action_in_a_vector_env_and_seeded_episodes():
    envs = gym.make_vec(
        ENV_ID, num_envs=4, vectorization_mode="sync", wrappers=[TangentAction]
    )
    assert envs.single_action_space == gym.spaces.Box(-1.0, 1.0, (3,), np.float64)
    envs.reset(seed=0)
    obs, reward, *_ = envs.step(envs.action_space.sample())
    assert obs.shape == (4, 7) and np.all(np.isfinite(reward))

    def episode():
        env = TangentAction(gym.make(ENV_ID))
        env.action_space.seed(2)
        env.reset(seed=9)
        return [env.step(env.action_space.sample())[0] for _ in range(20)]

    assert np.array_equal(episode(), episode())


def test_project_action_projects_and_reports():
    env = ProjectAction(MassSpringDamperEnv())
    env.reset(seed=0)
    bad = np.array([[2000.0, 0.0], [0.0, 1.0]])
    _, _, _, _, info = env.step(bad)
    assert math.isclose(info["action_projection"], math.hypot(1000.0, 9.0))
    assert np.allclose(env.unwrapped.stiffness, np.diag([1000.0, 10.0]))
    _, _, _, _, info = env.step(np.diag([300.0, 200.0]))
    assert info["action_projection"] == 0.0
    asymmetric = np.array([[300.0, 20.0], [0.0, 200.0]])
    _, _, _, _, info = env.step(asymmetric)
    assert np.allclose(env.unwrapped.stiffness, [[300.0, 10.0], [10.0, 200.0]])
    assert math.isclose(info["action_projection"], math.sqrt(200.0))
    with pytest.raises(ValueError, match="finite"):
        env.step(np.full((2, 2), np.nan))
    with pytest.raises(ValueError, match="shape"):
        env.step(np.eye(3))


def test_project_action_passes_check_env():
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        warnings.filterwarnings("ignore", message=UNWRAPPED_NOTICE)
        check_env(ProjectAction(gym.make(ENV_ID).unwrapped))
    assert isinstance(ProjectAction(MassSpringDamperEnv()).action_space, SPDSpace)


def test_tangent_action_accepts_the_round_off_of_rescale_action():
    # RescaleAction maps its Box (0.2, 0.9) onto [-1, 1] with an error of an ulp
    inner = TangentAction(gym.make(ENV_ID))
    rescaled = gym.wrappers.RescaleAction(inner, 0.2, 0.9)
    rescaled.reset(seed=0)
    for corner in corners(3):
        high = np.where(corner > 0, 0.9, 0.2)
        # what the wrapper hands down, round-off included
        forwarded = rescaled.action(high)
        assert np.max(np.abs(forwarded)) <= 1.0 + 4 * np.finfo(float).eps
        rescaled.step(high)
    over = np.array([1.0 + 2e-16, -1.0 - 2e-16, 0.0])
    np.testing.assert_allclose(inner.action(over), inner.action(np.array([1.0, -1.0, 0.0])))


def test_tangent_action_message_prints_the_value_with_all_its_digits():
    env = TangentAction(gym.make(ENV_ID))
    with pytest.raises(ValueError, match=r"max \|a\| = 1\.0000000001 "):
        env.action(np.array([1.0000000001, 0.0, 0.0]))
    with pytest.raises(ValueError, match=r"max \|a\| = 1\.000000000000001"):
        env.action(np.array([0.0, 1.0 + 5 * np.finfo(float).eps, 0.0]))


@pytest.mark.parametrize(
    "call",
    [
        lambda: TangentAction(gym.make(ENV_ID)).action(np.array([0.1j, 0.0, 0.0])),
        lambda: TangentAction(gym.make(ENV_ID), base=300.0 * np.eye(2) + 0j),
        lambda: ProjectAction(gym.make(ENV_ID)).step(np.eye(2) * (100 + 1e-9j)),
    ],
)
def test_wrappers_refuse_complex_input(call):
    with pytest.raises(ValueError, match="must be an array of real numbers"):
        call()


@pytest.mark.parametrize("action, match", [
    (np.array([0.5, 0.0, 0.0j]), "found complex"),
    (np.array([0.5, 0.0, 0.1 + 1.0j]), "found complex"),
    (np.array(["0.5", "0", "0"]), "found strings"),
])
def test_spectral_action_refuses_complex_and_string_actions(action, match):
    # before: the imaginary part was cut behind numpy's ComplexWarning, strings parsed
    env = SpectralAction(gym.make(ENV_ID))
    env.reset(seed=0)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        with pytest.raises(ValueError, match=match):
            env.step(action)


def test_spectral_action_takes_the_round_off_of_rescale_action():
    # RescaleAction maps these bounds' high to 1 + 1 ulp, which SpectralAction refused
    low = np.array([-6.1538511148125385, -3.8367755426188346, -9.97209935789211])
    high = np.array([9.8083533877623, 6.855419844806947, 6.504592762678163])
    spectral = SpectralAction(gym.make(ENV_ID))
    env = gym.wrappers.RescaleAction(spectral, low, high)
    assert np.abs(env.action(high)).max() > 1.0
    np.testing.assert_array_equal(spectral.action(env.action(high)),
                                  spectral.action(np.ones(3)))
    env.reset(seed=0)
    env.step(high)
    with pytest.raises(ValueError, match=r"\[-1, 1\]"):
        spectral.action(np.array([1.0 + 1e-12, 0.0, 0.0]))
