import gymnasium as gym
import numpy as np
import pytest
from standins import NoSwitchPolicy, ReplayPolicy

from evaluation.episode import make_env, run_episode, stiffness_columns
from methods import GoalSwitchingNotSupported
from spd_envs import Demonstration, manifold
from spd_envs.mass_spring_damper.demos import rotating_stiffness_profile


@pytest.fixture
def profile_demo():
    t = 0.01 * np.arange(60)
    return Demonstration(t=t, X=rotating_stiffness_profile(t))


@pytest.fixture
def env(profile_demo):
    e = make_env(dim=2, dt=0.01, n_steps=profile_demo.n_samples, reference=profile_demo.X)
    yield e
    e.close()


def test_columns_and_rows(env, profile_demo):
    frame = run_episode(env, ReplayPolicy().fit(profile_demo), seed=0)
    assert list(frame.columns) == [
        "step", "time", *stiffness_columns(2), "position_0", "position_1", "velocity_0",
        "velocity_1", "force_0", "force_1", "reward", "energy_injected",
    ]
    assert len(frame) == profile_demo.n_samples
    np.testing.assert_allclose(frame["time"], profile_demo.t)
    np.testing.assert_allclose(manifold.mat(frame[stiffness_columns(2)].to_numpy()), profile_demo.X)
    # the mass starts at rest at the rest position, and the forces move it
    assert np.all(frame.loc[0, ["position_0", "position_1", "velocity_0"]] == 0)
    assert frame["position_1"].abs().max() > 1e-4
    # reward with a reference: minus the Log-Euclidean distance, 0 for an exact replay
    np.testing.assert_allclose(frame["reward"], 0.0, atol=1e-10)


def test_same_seed_same_episode_and_recorded_state(env, profile_demo):
    policy = ReplayPolicy().fit(profile_demo)
    a = run_episode(env, policy, seed=3)
    b = run_episode(env, policy, seed=3)
    c = run_episode(env, policy, seed=4)
    assert a.equals(b)
    assert not np.allclose(a["force_0"], c["force_0"])
    # the recorded state is the one observed before each step: replaying the
    # stiffness through the raw env reproduces the positions
    raw = gym.make("spd_envs/MassSpringDamper-v0", horizon=profile_demo.n_samples,
                   max_episode_steps=profile_demo.n_samples).unwrapped
    raw.reset(seed=3)
    positions = []
    for X in profile_demo.X:
        positions.append(raw.position)
        raw.step(X)
    np.testing.assert_allclose(a[["position_0", "position_1"]].to_numpy(), positions)


def test_energy_injected_matches_its_definition(env, profile_demo):
    frame = run_episode(env, ReplayPolicy().fit(profile_demo), seed=1)
    x = frame[["position_0", "position_1"]].to_numpy()
    expected = [0.0] + [0.5 * x[k] @ (profile_demo.X[k] - profile_demo.X[k - 1]) @ x[k]
                        for k in range(1, profile_demo.n_samples)]
    np.testing.assert_allclose(frame["energy_injected"], expected, atol=1e-15)


@pytest.mark.parametrize("offset, first", [(0.0, 30), (0.3, 31), (1e-9, 31)])
def test_goal_switch_matches_reproduce(env, profile_demo, offset, first):
    policy = ReplayPolicy().fit(profile_demo)
    new_goal = np.diag([400.0, 100.0])
    switch = (0.3 + offset * 0.01, new_goal)
    frame = run_episode(env, policy, seed=0, goal_switch=switch)
    X = manifold.mat(frame[stiffness_columns(2)].to_numpy())
    np.testing.assert_allclose(X, policy.reproduce(goal_switch=switch), atol=1e-12)
    # the stand-in leaves its profile at the first step at or after t_switch
    np.testing.assert_allclose(X[: first + 1], profile_demo.X[: first + 1])
    assert not np.allclose(X[first + 1], profile_demo.X[first + 1])


def test_n_steps_and_bad_arguments(env, profile_demo):
    assert len(run_episode(env, ReplayPolicy().fit(profile_demo), seed=0, n_steps=7)) == 7
    with pytest.raises(ValueError, match="n_steps"):
        run_episode(env, ReplayPolicy().fit(profile_demo), seed=0, n_steps=0)
    with pytest.raises(ValueError, match="goal_switch"):
        run_episode(env, ReplayPolicy().fit(profile_demo), seed=0, goal_switch=(1.0,))
    with pytest.raises(ValueError, match="finite"):
        run_episode(env, ReplayPolicy().fit(profile_demo), seed=0,
                    goal_switch=(np.nan, profile_demo.X[0]))
    with pytest.raises(GoalSwitchingNotSupported, match="no goal to switch"):
        run_episode(env, NoSwitchPolicy().fit(profile_demo), seed=0,
                    goal_switch=(0.3, profile_demo.X[0]))


def test_stiffness_columns_are_validated_once_the_episode_ends(profile_demo):
    """An environment that takes any action still cannot put a non-symmetric one in the table."""

    class AnyAction(gym.Env):
        dt = 0.01

        def reset(self, *, seed=None, options=None):
            return np.zeros(7), {}

        def step(self, action):
            return np.zeros(7), 0.0, False, False, {}

    class Skewed(ReplayPolicy):
        def act(self, observation=None):
            return super().act(observation) + np.array([[0.0, 1.0], [0.0, 0.0]])

    with pytest.raises(ValueError, match="sym must be symmetric"):
        run_episode(AnyAction(), Skewed().fit(profile_demo), seed=0, n_steps=5)
