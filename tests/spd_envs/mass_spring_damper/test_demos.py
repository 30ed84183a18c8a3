"""Tests of spd_envs.demos: the paper's demonstration recorded on the environment."""

import math

import numpy as np
import pytest

from spd_envs import Demonstration, MassSpringDamperEnv
from spd_envs.mass_spring_damper.demos import (
    minimum_jerk,
    rotating_stiffness,
    rotating_stiffness_profile,
)
from spd_envs.mass_spring_damper.forces import ArrayForce, SinusoidForce


def test_default_stiffness_profile_is_unchanged():
    demo = rotating_stiffness()
    assert isinstance(demo, Demonstration)
    assert demo.n_samples == 400 and demo.dim == 2
    assert np.allclose(demo.t, 0.01 * np.arange(400))
    assert np.array_equal(demo.X, rotating_stiffness_profile(0.01 * np.arange(400)))
    # horizontal at the start, vertical at the end, eigenvalues 400 and 100 throughout
    assert np.allclose(demo.X[0], np.diag([400.0, 100.0]))
    assert np.allclose(demo.X[-1], np.diag([100.0, 400.0]))
    assert np.allclose(np.linalg.eigvalsh(demo.X), [100.0, 400.0])


def test_minimum_jerk_profile_values():
    assert np.allclose(minimum_jerk([0.0, 0.5, 1.0]), [0.0, 0.5, 1.0])
    u = np.linspace(0, 1, 101)
    assert np.all(np.diff(minimum_jerk(u)) >= 0)


def test_motion_is_recorded_from_rest_with_forces():
    demo = rotating_stiffness()
    for arr in (demo.positions, demo.velocities, demo.forces):
        assert arr.shape == (400, 2)
    assert np.array_equal(demo.positions[0], [0.0, 0.0])
    assert np.array_equal(demo.velocities[0], [0.0, 0.0])
    # the forces excite the mass: it moves by centimetres, not metres
    excursion = np.abs(demo.positions).max()
    assert 0.005 < excursion < 0.5
    assert np.std(demo.forces) > 1.0
    assert demo.meta["seed"] == 0 and "SmoothRandomForce" in demo.meta["force"]
    assert set(demo.to_frame().columns) >= {"t", "X_00", "position_1", "force_0"}


def test_seeded():
    a, b, c = rotating_stiffness(seed=3), rotating_stiffness(seed=3), rotating_stiffness(seed=4)
    assert np.array_equal(a.positions, b.positions) and np.array_equal(a.forces, b.forces)
    assert not np.allclose(a.forces, c.forces)
    assert np.array_equal(a.X, c.X)


def test_recording_is_a_replay_of_the_environment():
    demo = rotating_stiffness(seed=1)
    env = MassSpringDamperEnv(force=ArrayForce(demo.forces))
    obs, _ = env.reset(seed=123)
    positions = []
    for k in range(demo.n_samples):
        positions.append(obs[:2])
        obs, *_ = env.step(demo.X[k])
    assert np.allclose(positions, demo.positions, rtol=0, atol=1e-15)


def test_velocity_is_consistent_with_the_positions():
    demo = rotating_stiffness()
    # trapezoidal rule on the exact trajectory: error O(dt^2 * jerk), far below the motion
    increments = np.diff(demo.positions, axis=0)
    trapezoid = 0.5 * 0.01 * (demo.velocities[1:] + demo.velocities[:-1])
    assert np.abs(increments - trapezoid).max() < 1e-2 * np.abs(increments).max()


def test_no_force_means_no_motion_and_other_profiles():
    still = rotating_stiffness(force="none")
    assert np.array_equal(still.positions, np.zeros((400, 2)))
    wave = rotating_stiffness(force=SinusoidForce(amplitude=5.0, frequency=1.0), n_samples=50)
    t = 0.01 * np.arange(50)
    assert np.allclose(wave.forces[:, 0], 5.0 * np.sin(2 * math.pi * t))


def test_three_dof_and_custom_settings():
    demo = rotating_stiffness(
        eigenvalues=(500.0, 200.0, 50.0), n_samples=30, dt=0.02, env_kwargs={"mass": 2.0}
    )
    assert demo.X.shape == (30, 3, 3) and demo.positions.shape == (30, 3)
    assert demo.meta["mass"] == 2.0
    wide = rotating_stiffness(eigenvalues=(2000.0, 5.0), n_samples=10)
    assert np.allclose(np.linalg.eigvalsh(wide.X), [5.0, 2000.0])


@pytest.mark.parametrize(
    "kwargs, words",
    [
        (dict(n_samples=2), "n_samples"),
        (dict(n_samples="400"), r"n_samples must be an integer >= 3; found '400' \(str\)"),
        (dict(n_samples=None), r"n_samples must be an integer >= 3; found None"),
        (dict(dt=0.0), "dt"),
        (dict(dt="0.01"), r"dt must be a finite number > 0; found '0.01' \(str\)"),
        (dict(eigenvalues=(1.0,)), "eigenvalues"),
        (dict(env_kwargs={"horizon": 5}), "horizon"),
        (dict(force="gusts"), "force"),
    ],
)
def test_bad_arguments(kwargs, words):
    with pytest.raises(ValueError, match=words):
        rotating_stiffness(**kwargs)
