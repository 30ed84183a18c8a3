"""EnergyTank: the tank never goes negative and bounds the injected energy."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from spd_envs import MassSpringDamperEnv, SPDSpace
from spd_envs.manifold import log_map
from spd_envs.mass_spring_damper.energy_tank import EnergyTank

HORIZON = 60


def _run(tank, actions, seed):
    """Step ``actions``; return the injected energies computed here from the states."""
    base = tank.unwrapped
    tank.reset(seed=seed, options={"position": np.array([0.05, -0.03])})
    injected, refills, levels = [], [], []
    previous = None
    for k in actions:
        e = base.position - base.rest_position
        _, _, _, truncated, info = tank.step(k)
        applied = base.stiffness
        injected.append(0.0 if previous is None else 0.5 * e @ (applied - previous) @ e)
        previous = applied
        refills.append(info["tank_refill"])
        levels.append(info["tank_level"])
        assert info["tank_level"] >= 0.0
        assert 0.0 <= info["tank_scale"] <= 1.0
        np.testing.assert_allclose(info["tank_injected"], injected[-1], atol=1e-12)
    return np.array(injected), np.array(refills), np.array(levels)


@given(st.integers(0, 2**31 - 1), st.floats(0.01, 2.0), st.sampled_from(["random", "adversarial"]))
@settings(max_examples=12)
def test_tank_never_negative_and_injection_bounded_with_zero_damping(seed, capacity, kind):
    env = MassSpringDamperEnv(damping=0.0, force="random", horizon=HORIZON)
    tank = EnergyTank(env, capacity=capacity)
    space = SPDSpace(2, 10.0, 1000.0, seed=seed)
    if kind == "random":
        actions = [space.sample() for _ in range(HORIZON)]
        injected, refills, _ = _run(tank, actions, seed)
    else:
        # adversary: each step picks the stiffness of the space that injects the most
        # at the current deflection (max along it, min across), alternating with the minimum
        base = tank.unwrapped
        tank.reset(seed=seed, options={"position": np.array([0.05, -0.03])})
        injected, refills, previous, scales = [], [], None, []
        for t in range(HORIZON):
            e = base.position - base.rest_position
            u = e / max(np.linalg.norm(e), 1e-12)
            along = np.outer(u, u)
            k = 1000.0 * along + 10.0 * (np.eye(2) - along) if t % 2 else 10.0 * np.eye(2)
            _, _, _, _, info = tank.step(0.5 * (k + k.T))
            applied = base.stiffness
            injected.append(0.0 if previous is None else 0.5 * e @ (applied - previous) @ e)
            previous = applied
            refills.append(info["tank_refill"])
            scales.append(info["tank_scale"])
            assert info["tank_level"] >= 0.0
        injected, refills = np.array(injected), np.array(refills)
        # the adversary asks for more than any of these tanks holds: it is scaled back
        assert min(scales) < 1.0
    # zero damping: nothing refills the tank but round-off
    assert np.all(np.abs(refills) < 1e-9)
    assert np.all(np.cumsum(injected) <= capacity + np.cumsum(refills) + 1e-9)


def test_scaled_back_change_is_on_the_geodesic_and_exhausts_the_tank():
    env = MassSpringDamperEnv(damping=0.0, force="none", horizon=3)
    tank = EnergyTank(env, capacity=0.1)
    tank.reset(seed=0, options={"position": np.array([0.1, 0.0])})
    k0 = 100.0 * np.eye(2)
    tank.step(k0)
    e = env.position
    k1 = np.diag([900.0, 50.0])
    _, _, _, _, info = tank.step(k1)
    # the full change would inject 0.5 * 800 * e_x^2, far more than 0.1 J
    assert 0.5 * 800.0 * e[0] ** 2 > 0.1
    s = info["tank_scale"]
    assert 0.0 < s < 1.0
    np.testing.assert_allclose(info["tank_injected"], 0.1, rtol=1e-6)
    expected = np.diag([100.0 * 9.0**s, 100.0 * 0.5**s])
    np.testing.assert_allclose(env.stiffness, expected, rtol=1e-8)
    np.testing.assert_allclose(log_map(k0, env.stiffness), s * log_map(k0, k1), atol=1e-6)
    assert info["tank_level"] < 1e-6


def test_damping_refills_the_tank_up_to_capacity():
    env = MassSpringDamperEnv(damping=5.0, force="random", horizon=200)
    tank = EnergyTank(env, capacity=0.5, initial_level=0.0)
    tank.reset(seed=1)
    levels = [tank.step(300.0 * np.eye(2))[4]["tank_level"] for _ in range(200)]
    assert levels[-1] > 0.0 and max(levels) <= 0.5


def test_bad_arguments():
    env = MassSpringDamperEnv()
    with pytest.raises(ValueError, match="capacity"):
        EnergyTank(env, capacity=0.0)
    with pytest.raises(ValueError, match="initial_level"):
        EnergyTank(env, capacity=1.0, initial_level=2.0)
    tank = EnergyTank(env)
    tank.reset(seed=0)
    with pytest.raises(ValueError, match="eigenvalues"):
        tank.step(np.diag([1.0, 100.0]))


@pytest.mark.parametrize("kwargs, match", [
    ({"tolerance": 1e-300}, "tolerance must be >="),
    ({"tolerance": 0.0}, "tolerance"),
    ({"tolerance": float("nan")}, "tolerance"),
    ({"capacity": True}, "capacity must be a finite number > 0"),
    ({"capacity": "1"}, "capacity must be a finite number > 0"),
    ({"initial_level": True}, "initial_level"),
    ({"initial_level": -1.0}, "initial_level"),
])
def test_bad_parameters_are_a_value_error_naming_them(kwargs, match):
    # before: tolerance=1e-300 hung the first scaled-back step; capacity=True was 1 J
    # and capacity="1" a TypeError
    env = MassSpringDamperEnv()
    with pytest.raises(ValueError, match=match):
        EnergyTank(env, **kwargs)


def test_the_finest_tolerance_returns():
    tank = EnergyTank(MassSpringDamperEnv(), capacity=1e-6, tolerance=np.finfo(float).eps)
    tank.reset(seed=0, options={"position": np.array([0.05, -0.03])})
    tank.step(20.0 * np.eye(2))
    _, _, _, _, info = tank.step(900.0 * np.eye(2))
    assert info["tank_scale"] < 1.0
    assert info["tank_injected"] <= 1e-6 + 1e-12
