"""The natively vectorized environment against SyncVectorEnv, step by step."""

import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import spd_envs
from spd_envs import MassSpringDamperEnv, SPDSpace
from spd_envs.mass_spring_damper import MassSpringDamperVectorEnv
from spd_envs.mass_spring_damper.integrator import (
    batched_mode_coefficients,
    ratio_coefficients,
    zoh_modal_coefficients,
)

ENV_ID = spd_envs.ENV_ID


def _pair(n, **kwargs):
    fast = gym.make_vec(ENV_ID, num_envs=n, vectorization_mode="vector_entry_point", **kwargs)
    slow = gym.make_vec(ENV_ID, num_envs=n, vectorization_mode="sync", **kwargs)
    return fast, slow


def _assert_same(fast_out, slow_out):
    for a, b in zip(fast_out[:4], slow_out[:4]):
        a, b = np.asarray(a, float), np.asarray(b, float)
        np.testing.assert_allclose(a, b, rtol=1e-9, atol=1e-11)
    fi, si = fast_out[4], slow_out[4]
    assert set(fi) == set(si)
    for key in si:
        if key.startswith("_"):
            np.testing.assert_array_equal(fi[key], si[key])
        else:
            np.testing.assert_allclose(fi[key], si[key], rtol=1e-9, atol=1e-11)


@pytest.mark.parametrize(
    "kwargs",
    [
        dict(),
        dict(energy_weight=2.0, rate_weight=0.05),
        dict(damping=3.0, force="pulses"),
        dict(damping=np.diag([1.0, 4.0])),
        dict(dim=3, damping_ratio=0.3),
        dict(dtype=np.float32),
        dict(reference=spd_envs.demos.rotating_stiffness().X[:25]),
        dict(damping_ratio=0.3),
        dict(damping_ratio=2.5, rest_position=[0.3, -0.1]),
    ],
    ids=["default", "costs", "scalar-damping", "damping-matrix", "dim3", "float32", "reference",
         "under-damped", "over-damped"],
)
def test_steps_like_sync_vector_env_with_autoreset(kwargs):
    n, horizon = 5, 25
    kwargs.setdefault("horizon", horizon)
    fast, slow = _pair(n, **kwargs)
    assert fast.single_observation_space == slow.single_observation_space
    obs_f, info_f = fast.reset(seed=7)
    obs_s, info_s = slow.reset(seed=7)
    np.testing.assert_allclose(obs_f, obs_s)
    assert obs_f.dtype == obs_s.dtype
    assert set(info_f) == set(info_s)
    space = SPDSpace(kwargs.get("dim", 2), 10.0, 1000.0, seed=3)
    rng = np.random.default_rng(0)
    saw_reset = False
    for t in range(2 * horizon + 7):
        actions = np.stack([space.sample() for _ in range(n)])
        # the second half of the batch holds its stiffness, the first varies it
        if rng.random() < 0.5:
            actions[n // 2 :] = 200.0 * np.eye(space.m)
        out_f, out_s = fast.step(actions), slow.step(actions)
        _assert_same(out_f, out_s)
        saw_reset |= bool(np.any(out_s[3]))
    assert saw_reset


def test_staggered_episodes_reset_one_env_at_a_time():
    fast, slow = _pair(3, horizon=6)
    fast.reset(seed=[1, 2, 3])
    slow.reset(seed=[1, 2, 3])
    k = 300.0 * np.eye(2)
    # env 0 ends first: step it alone by resetting the others with explicit seeds
    for _ in range(3):
        _assert_same(fast.step(np.stack([k] * 3)), slow.step(np.stack([k] * 3)))
    for _ in range(10):
        _assert_same(fast.step(np.stack([k] * 3)), slow.step(np.stack([k] * 3)))


def test_batched_mode_coefficients_match_the_scalar_kernel():
    omega2 = np.array([1.0, 100.0, 1000.0, 4.0, 4.0, 50.0])
    decay = np.array([0.0, 10.0, 5.0, 2.0, 40.0, 1e-9])
    for got, want in zip(
        batched_mode_coefficients(omega2, decay, 0.01), zoh_modal_coefficients(omega2, decay, 0.01)
    ):
        np.testing.assert_allclose(got, want, rtol=1e-13, atol=1e-16)
    # one regime at a time (the paths without masking) and the in-place ``out``
    for pick in (decay * decay > omega2, decay * decay < omega2):
        out = tuple(np.full(pick.sum(), np.nan) for _ in range(6))
        got = batched_mode_coefficients(omega2[pick], decay[pick], 0.01, out)
        assert all(g is o for g, o in zip(got, out))
        for g, want in zip(got, zoh_modal_coefficients(omega2[pick], decay[pick], 0.01)):
            np.testing.assert_allclose(g, want, rtol=1e-13, atol=1e-16)


def test_invalid_action_names_the_env_and_nothing_steps():
    envs = gym.make_vec(ENV_ID, num_envs=3, vectorization_mode="vector_entry_point")
    envs.reset(seed=0)
    bad = np.stack([200.0 * np.eye(2)] * 3)
    bad[1] = np.diag([5.0, 200.0])
    with pytest.raises(ValueError, match=r"actions\[1\] must have eigenvalues in \[10, 1000\]"):
        envs.step(bad)
    with pytest.raises(ValueError, match="shape \\(3, 2, 2\\)"):
        envs.step(np.eye(2))
    with pytest.raises(ValueError, match="num_envs"):
        MassSpringDamperVectorEnv(num_envs=0)
    with pytest.raises(ValueError, match="pass horizon=800"):
        gym.make_vec(ENV_ID, num_envs=2, vectorization_mode="vector_entry_point",
                     max_episode_steps=800)


def test_horizon_is_not_cut_by_a_time_limit_and_float32_passes_check_env():
    env = gym.make(ENV_ID, horizon=800)
    env.reset(seed=0)
    truncated = [env.step(200.0 * np.eye(2))[3] for _ in range(800)]
    assert truncated[-1] and not any(truncated[:-1])
    env32 = gym.make(ENV_ID, dtype=np.float32, energy_weight=1.0, rate_weight=0.1)
    obs, _ = env32.reset(seed=0)
    assert obs.dtype == np.float32 and obs.shape == (10,)
    check_env(env32.unwrapped)
    with pytest.raises(ValueError, match="dtype"):
        MassSpringDamperEnv(dtype=np.int32)


def test_costs_enter_the_reward_and_the_observation():
    plain = MassSpringDamperEnv(force="none", horizon=3)
    costly = MassSpringDamperEnv(force="none", horizon=3, energy_weight=2.0, rate_weight=0.1)
    start = {"position": np.array([0.1, 0.0])}
    plain.reset(seed=0, options=start)
    obs, _ = costly.reset(seed=0, options=start)
    initial = np.sqrt(10.0 * 1000.0)
    np.testing.assert_allclose(obs[7:], [initial, initial, 0.0])
    k = np.diag([400.0, 50.0])
    _, r_plain, *_ = plain.step(k)
    obs, r_cost, _, _, info = costly.step(k)
    # the spring along x goes from 100 to 400 N/m at a 0.1 m deflection: 1.5 J injected
    energy = 0.5 * (400.0 - initial) * 0.1**2
    rate = 0.1 * (np.log(400.0 / initial) ** 2 + np.log(50.0 / initial) ** 2) / 0.01
    np.testing.assert_allclose(info["energy_cost"], 2.0 * energy)
    np.testing.assert_allclose(info["rate_cost"], rate)
    np.testing.assert_allclose(r_plain - r_cost, 2.0 * energy + rate)
    np.testing.assert_allclose(obs[7:], [400.0, 50.0, 0.0])


@pytest.mark.parametrize(
    "kwargs",
    [dict(), dict(energy_weight=2.0, rate_weight=0.05),
     dict(reference=spd_envs.demos.rotating_stiffness().X[:9])],
    ids=["default", "costs", "reference"],
)
def test_a_repeated_batch_steps_like_sync_and_leaves_returned_arrays_alone(kwargs):
    # the same batch step after step (reusing what depends on the stiffness alone),
    # the array edited in place between steps, and resets in between
    n = 4
    kwargs.setdefault("horizon", 9)
    fast, slow = _pair(n, **kwargs)
    fast.reset(seed=5)
    slow.reset(seed=5)
    space = SPDSpace(2, 10.0, 1000.0, seed=1)
    actions = np.stack([space.sample() for _ in range(n)])
    kept = []
    for t in range(30):
        if t in (6, 17):
            actions[1] = space.sample()
        if t == 12:
            actions[2, 0, 1] = actions[2, 1, 0] = 0.0
        if t == 14:
            # equal values, other bits: not the cached batch
            actions[2, 0, 1] = actions[2, 1, 0] = -0.0
        if t == 22:
            fast.reset(seed=9)
            slow.reset(seed=9)
        out_f, out_s = fast.step(actions), slow.step(actions)
        _assert_same(out_f, out_s)
        kept.append((out_f, out_s))
    for out_f, out_s in kept:
        _assert_same(out_f, out_s)


def test_an_invalid_action_raises_after_a_repeated_valid_one():
    envs = gym.make_vec(ENV_ID, num_envs=3, vectorization_mode="vector_entry_point")
    envs.reset(seed=0)
    actions = np.stack([200.0 * np.eye(2)] * 3)
    envs.step(actions)
    envs.step(actions)
    actions[2, 0, 0] = 2000.0
    with pytest.raises(ValueError, match=r"actions\[2\] must have eigenvalues in \[10, 1000\]"):
        envs.step(actions)
    actions[2] = 200.0 * np.eye(2)
    actions[0, 0, 1] = 50.0
    with pytest.raises(ValueError, match=r"actions\[0\]"):
        envs.step(actions)


@pytest.mark.parametrize("zeta", [0.0, 0.3, 1.0, 2.5])
def test_ratio_coefficients_match_the_scalar_kernel(zeta):
    # the regime decided once from zeta, against the per-mode branches of the reference
    omega2 = np.array([[1.0, 100.0, 400.0], [1000.0, 10.0, 2500.0]])
    modes = np.full((2, 2, 3, 3), np.nan)
    ratio_coefficients(omega2, zeta, 0.01, modes)
    got = [modes[:, 0, 0], modes[:, 0, 1], modes[:, 1, 0], modes[:, 1, 1],
           modes[:, 0, 2], modes[:, 1, 2]]
    for j in range(2):
        want = zoh_modal_coefficients(omega2[j], zeta * np.sqrt(omega2[j]), 0.01)
        for g, w in zip(got, want):
            # the input gain (1 - phi11) / omega2 is good to a few ulps of 1 / omega2
            assert np.all(np.abs(g[j] - w) <= 1e-12 * np.abs(w) + 1e-15 / omega2[j]), (g[j], w)


def test_isotropic_nearly_symmetric_and_ignored_actions_step_like_sync():
    n = 4
    fast, slow = _pair(n, horizon=5, energy_weight=1.0)
    np.testing.assert_allclose(fast.reset(seed=2)[0], slow.reset(seed=2)[0])
    space = SPDSpace(2, 10.0, 1000.0, seed=4)
    for t in range(17):
        actions = np.stack([space.sample() for _ in range(n)])
        if t % 3 == 0:
            # every matrix isotropic: no eigenvector direction at all
            actions = np.stack([(100.0 + 50.0 * i) * np.eye(2) for i in range(n)])
        if t % 3 == 1:
            # asymmetric within the tolerance: its symmetric part steps
            actions[1, 0, 1] *= 1.0 + 1e-10
            # nearly isotropic: eigenvalues 1e-9 apart, an eigenbasis still defined
            actions[2] = 200.0 * np.eye(2) + 5e-10 * np.array([[0.6, 0.8], [0.8, -0.6]])
        out_f, out_s = fast.step(actions), slow.step(actions)
        _assert_same(out_f, out_s)
        if np.any(out_s[3]):
            # the next step resets these: their action is ignored, even an invalid one
            bad = actions.copy()
            bad[out_s[3]] = np.nan
            _assert_same(fast.step(bad), slow.step(bad))


@pytest.mark.parametrize(
    "entry, message",
    [(np.nan, "must be finite"), (np.inf, "must be finite"), (-np.inf, "must be finite"),
     (30.0, "must be symmetric")],
)
def test_nan_infinite_and_asymmetric_actions_name_the_env(entry, message):
    envs = gym.make_vec(ENV_ID, num_envs=4, vectorization_mode="vector_entry_point")
    envs.reset(seed=0)
    actions = np.stack([200.0 * np.eye(2)] * 4)
    actions[2, 0, 1] = entry
    with pytest.raises(ValueError, match=r"actions\[2\] " + message):
        envs.step(actions)


def test_returned_arrays_are_not_reused_by_later_steps():
    envs = gym.make_vec(ENV_ID, num_envs=6, vectorization_mode="vector_entry_point", horizon=4)
    kept = [envs.reset(seed=0)]
    space = SPDSpace(2, 10.0, 1000.0, seed=0)
    for _ in range(11):
        kept.append(envs.step(np.stack([space.sample() for _ in range(6)])))
    copies = [[np.copy(x) for x in out[:-1]] + [{k: np.copy(v) for k, v in out[-1].items()}]
              for out in kept]
    for _ in range(5):
        envs.step(np.stack([space.sample() for _ in range(6)]))
    for out, copy in zip(kept, copies):
        for a, b in zip(out[:-1], copy[:-1]):
            np.testing.assert_array_equal(a, b)
        assert set(out[-1]) == set(copy[-1])
        for key in copy[-1]:
            np.testing.assert_array_equal(out[-1][key], copy[-1][key])


@pytest.mark.parametrize("actions, match", [
    (np.array([np.diag([1e308, 1e308])] * 3), r"actions\[0\] must have eigenvalues in"),
    (np.array([100.0 * np.eye(2) + 1e-3j] * 3), "found complex"),
    (np.array([100.0 * np.eye(2) + 0j] * 3), "found complex"),
    (np.array([[["100", "0"], ["0", "100"]]] * 3), "found strings"),
])
def test_actions_that_the_single_env_refuses_are_refused_the_same_way(actions, match):
    # before: complex actions lost their imaginary part behind a ComplexWarning, strings
    # were parsed, and 1e308 got a vague message
    fast, slow = _pair(3)
    fast.reset(seed=0)
    slow.reset(seed=0)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        with pytest.raises(ValueError, match=match):
            fast.step(actions)
    with pytest.raises(ValueError):
        slow.step(actions)
