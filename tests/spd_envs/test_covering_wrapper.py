"""SpectralAction: a Box that covers the whole SPD action space."""

import math

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env
from hypothesis import given
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from spd_envs import ENV_ID, MassSpringDamperEnv
from spd_envs.wrappers import SpectralAction

LO, HI = 10.0, 1000.0
log_eig = st.floats(math.log(LO), math.log(HI))
WRAPPERS = {m: SpectralAction(MassSpringDamperEnv(dim=m, force="none")) for m in (2, 3)}


def _stiffness(logs, rotation):
    w = np.exp(np.array(logs))
    # the bounds themselves, as a user would write them
    w[np.isclose(w, LO, rtol=1e-12)] = LO
    w[np.isclose(w, HI, rtol=1e-12)] = HI
    k = (rotation * w) @ rotation.T
    return 0.5 * (k + k.T)


@given(st.lists(log_eig, min_size=2, max_size=2), st.floats(-4.0, 4.0),
       st.sampled_from([0, 1, 2]))
def test_every_2x2_stiffness_roundtrips_through_the_box(logs, angle, snap):
    if snap == 1:
        logs = [math.log(LO), math.log(HI)]
    elif snap == 2:
        logs = [logs[0], logs[0]]  # isotropic: any rotation is an eigenbasis
    c, s = math.cos(angle), math.sin(angle)
    k = _stiffness(logs, np.array([[c, -s], [s, c]]))
    wrapper = WRAPPERS[2]
    a = wrapper.reverse_action(k)
    assert np.all(np.abs(a) <= 1.0 + 1e-12)  # round-off at the bounds accepted
    back = wrapper.action(np.clip(a, -1.0, 1.0))
    np.testing.assert_allclose(back, k, rtol=1e-12, atol=1e-12 * np.abs(k).max())


@given(st.lists(log_eig, min_size=3, max_size=3), st.integers(0, 2**31 - 1))
def test_every_3x3_stiffness_roundtrips_through_the_box(logs, seed):
    rotation = Rotation.random(random_state=seed).as_matrix()
    k = _stiffness(logs, rotation)
    wrapper = WRAPPERS[3]
    a = wrapper.reverse_action(k)
    assert np.all(np.abs(a) <= 1.0 + 1e-9)
    back = wrapper.action(np.clip(a, -1.0, 1.0))
    np.testing.assert_allclose(back, k, rtol=1e-9, atol=1e-9 * np.abs(k).max())


@pytest.mark.parametrize("dim", [2, 3])
def test_every_box_point_and_corner_is_a_valid_stiffness(dim):
    env = MassSpringDamperEnv(dim=dim)
    wrapper = SpectralAction(env)
    n = wrapper.action_space.shape[0]
    rng = np.random.default_rng(0)
    corners = np.array(np.meshgrid(*[[-1.0, 1.0]] * n)).reshape(n, -1).T
    for a in np.concatenate([corners, rng.uniform(-1.0, 1.0, (200, n))]):
        assert env.action_space.contains(wrapper.action(a))
    w = np.linalg.eigvalsh(wrapper.action(np.concatenate([[-1.0, 1.0], np.zeros(n - 2)])))
    np.testing.assert_allclose([w[0], w[-1]], [LO, HI], rtol=1e-12)


# the wrapper is what is checked, so Gymnasium's advice to check env.unwrapped does not apply
@pytest.mark.filterwarnings("ignore:.*is different from the unwrapped version:UserWarning")
@pytest.mark.parametrize("dtype", [np.float64, np.float32])
def test_check_env_passes_and_float32_box(dtype):
    env = SpectralAction(gym.make(ENV_ID, dtype=dtype).unwrapped, dtype=dtype)
    assert env.action_space.dtype == dtype
    check_env(env)
    env.reset(seed=0)
    obs, reward, *_ = env.step(env.action_space.sample())
    assert obs.dtype == dtype and np.isfinite(reward)


def test_reaches_what_tangent_action_cannot():
    # 600 N/m isotropic: outside TangentAction's [26, 385] N/m isotropic range
    wrapper = SpectralAction(MassSpringDamperEnv())
    a = wrapper.reverse_action(600.0 * np.eye(2))
    np.testing.assert_allclose(wrapper.action(a), 600.0 * np.eye(2), rtol=1e-12)


def test_bad_input_is_refused():
    wrapper = SpectralAction(MassSpringDamperEnv())
    with pytest.raises(ValueError, match=r"\[-1, 1\]"):
        wrapper.action(np.array([1.5, 0.0, 0.0]))
    with pytest.raises(ValueError, match="shape"):
        wrapper.action(np.zeros(2))
    with pytest.raises(ValueError, match="eigenvalues in"):
        wrapper.reverse_action(np.diag([5.0, 100.0]))
    with pytest.raises(ValueError, match="dtype"):
        SpectralAction(MassSpringDamperEnv(), dtype=np.int32)
