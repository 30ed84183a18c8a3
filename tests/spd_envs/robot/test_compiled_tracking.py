"""Manipulability tracking's compiled step against the numpy step (the reference).

The kernel sums its products in another order than numpy, so the comparisons are
to round-off: one step from random Panda states to 1e-11 of the largest joint
velocity (measured: at most 3e-12 over 280 states, all laws), whole runs at
damping 0.03 to 1e-12 rad (measured: at most 3e-14 rad over 1000 steps).
At damping 1e-3 the main task amplifies round-off into the trajectory, for the
numpy loop's own variants too, so long runs are compared damped.
"""

from __future__ import annotations

import warnings

import numpy as np
import pytest
from helpers import TRACKING_LAWS

pytest.importorskip("mujoco")

from spd_envs import native  # noqa: E402
from spd_envs.robot import compiled_loop, compiled_tracking  # noqa: E402
from spd_envs.robot import manipulability as mm  # noqa: E402
from spd_envs.robot.kinematics import PandaModel  # noqa: E402
from spd_envs.robot.planar import PlanarArm  # noqa: E402

Q_DESIRED = np.array([-0.641, -0.050, 0.165, -1.031, 0.882, 1.672, 0.058])
_LAWS = TRACKING_LAWS
_IDS = ["-".join(law.values()) for law in _LAWS]


@pytest.fixture(scope="module")
def panda() -> PandaModel:
    return PandaModel()


@pytest.fixture(scope="module")
def lib():
    return compiled_tracking.load()


def _general(monkeypatch, *args, **kwargs):
    """track with the controller's general numpy step at every step."""
    with monkeypatch.context() as patch:
        patch.setattr(mm, "mujoco", None)
        return mm.track(*args, control_loop="python", **kwargs)


def _one_step(lib, ctrl, q, x, jac, desired, target, velocity, dt):
    """The kernel's step 0 from (q, x, jac): (taken, qdot, M)."""
    qs, xs, ms = q[None].copy(), x[None].copy(), np.zeros((1, 3, 3))
    def one(a):
        return None if a is None else np.asarray(a, dtype=float)[None]

    loop = compiled_tracking.Tracker(lib, ctrl, qs, xs, ms, dt, one(desired), one(target),
                                     one(velocity))
    loop.jac[:] = jac
    taken = loop.step(0)
    return taken, loop.qdot.copy(), ms[0]


@pytest.mark.parametrize("law", _LAWS, ids=_IDS)
@pytest.mark.parametrize("weighted", [False, True])
def test_compiled_step_is_the_general_step(panda, lib, law, weighted):
    rng = np.random.default_rng(7)
    weights = rng.uniform(0.5, 2.0, 7) if weighted else None
    ctrl = mm.ManipulabilityController(**law, gain=10.0, damping=0.03, weights=weights,
                                       rest_posture=panda.q_home)
    desired = mm.manipulability(panda.jacobian(Q_DESIRED), weights=weights)
    for q in rng.uniform(panda.q_min, panda.q_max, (5, 7)):
        x, jac = panda.tip_kinematics(q)
        target, velocity = x + rng.normal(0, 0.01, 3), rng.normal(0, 0.1, 3)
        want, m_want = ctrl._step(q, jac, desired, x, target, velocity, 1e-3)
        taken, got, m_got = _one_step(lib, ctrl, q, x, jac, desired, target, velocity, 1e-3)
        assert taken
        np.testing.assert_allclose(m_got, m_want, rtol=1e-13, atol=1e-15)
        np.testing.assert_allclose(got, want, rtol=0, atol=1e-11 * np.abs(want).max())


def _circle(panda, n_steps):
    t = np.linspace(0, 2 * np.pi, n_steps)
    return panda.tip_position(panda.q_home) + 0.05 * np.stack(
        [np.zeros(n_steps), np.sin(t), 1 - np.cos(t)], axis=1)


@pytest.mark.parametrize("law", _LAWS, ids=_IDS)
@pytest.mark.parametrize("weighted", [False, True])
def test_compiled_runs_are_the_general_runs(panda, law, weighted, monkeypatch):
    """1000 steps: MuJoCo's kinematics in C, and per step from a Python kinematics."""
    weights = np.linspace(0.6, 1.8, 7) if weighted else None
    ctrl = mm.ManipulabilityController(**law, gain=3.0, damping=0.03, weights=weights,
                                       rest_posture=panda.q_home, lower=panda.q_min,
                                       upper=panda.q_max)
    n_steps = 1000
    target = _circle(panda, n_steps)
    kwargs = {"n_steps": n_steps, "dt": 1e-3,
              "desired": mm.manipulability(panda.jacobian(Q_DESIRED), weights=weights),
              **({} if law["mode"] == "main" else {"target": target,
                                                   "target_velocity": np.zeros(3)})}
    run = mm.track(panda.tip_kinematics, panda.q_home, ctrl, control_loop="c", **kwargs)
    per_step = mm.track(lambda q: panda.tip_kinematics(q), panda.q_home, ctrl,
                        control_loop="c", **kwargs)
    general = _general(monkeypatch, panda.tip_kinematics, panda.q_home, ctrl, **kwargs)
    assert run.control_loop == per_step.control_loop == "c"
    assert run.control_loop_fallback is None
    assert general.control_loop == "python"
    for name in ("q", "position", "manipulability"):
        np.testing.assert_array_equal(getattr(run, name), getattr(per_step, name))
    np.testing.assert_allclose(run.q, general.q, rtol=0, atol=1e-12)
    np.testing.assert_allclose(run.position, general.position, rtol=0, atol=1e-12)
    np.testing.assert_allclose(run.manipulability, general.manipulability, rtol=1e-11)
    np.testing.assert_allclose(run.distance, general.distance, rtol=1e-9, atol=1e-12)


@pytest.mark.parametrize("law", _LAWS, ids=_IDS)
def test_clamped_steps_go_through_the_general_step(panda, law, monkeypatch):
    """Limits 0.02 rad around the start: the clamped steps are the numpy step's."""
    q0 = panda.q_home
    lower, upper = q0 - 0.02, q0 + 0.02
    ctrl = mm.ManipulabilityController(**law, gain=10.0, damping=0.03, rest_posture=q0 + 0.5,
                                       lower=lower, upper=upper)
    target = panda.tip_position(q0) + (0.02 * np.sin(np.linspace(0, np.pi, 200))[:, None]
                                       * np.array([0, 1, 1]))
    kwargs = {"n_steps": 200, "dt": 1e-3,
              "desired": mm.manipulability(panda.jacobian(Q_DESIRED)),
              **({} if law["mode"] == "main" else {"target": target})}
    compiled = mm.track(panda.tip_kinematics, q0, ctrl, control_loop="c", **kwargs)
    per_step = mm.track(lambda q: panda.tip_kinematics(q), q0, ctrl, control_loop="c",
                        **kwargs)
    general = _general(monkeypatch, panda.tip_kinematics, q0, ctrl, **kwargs)
    at_limit = np.isclose(general.q, lower, atol=1e-12) | np.isclose(general.q, upper,
                                                                      atol=1e-12)
    assert at_limit.any()
    assert np.all(compiled.q >= lower) and np.all(compiled.q <= upper)
    np.testing.assert_array_equal(compiled.q, per_step.q)
    np.testing.assert_allclose(compiled.q, general.q, rtol=0, atol=1e-12)
    np.testing.assert_allclose(compiled.manipulability, general.manipulability, rtol=1e-11)


def test_singular_steps_are_left_to_the_general_step(lib, monkeypatch):
    """A planar arm under the translation tasks: J J^T and M are exactly singular.

    The kernel declines the tip task's solves and the logarithm; the Euclidean main
    task (damped J_m only) it takes. Whole runs equal the numpy loop's.
    """
    arm = PlanarArm((4.0, 4.0, 4.0, 4.0))
    q0 = np.array([-np.pi / 2, np.pi / 6, np.pi / 2, 1.4])
    x, jac = arm.kinematics(q0)
    desired = np.diag([20.0, 150.0, 1.0])
    for law, taken in ((_LAWS[0], False), (_LAWS[1], True), (_LAWS[3], False),
                       (_LAWS[5], False), (_LAWS[6], False)):
        ctrl = mm.ManipulabilityController(**law, damping=0.03, rest_posture=q0 + 0.3)
        assert _one_step(lib, ctrl, q0, x, jac, desired, x, None, 0.01)[0] is taken, law
    ctrl = mm.ManipulabilityController(mode="posture", damping=0.03, rest_posture=q0 + 0.3)
    kwargs = {"n_steps": 20, "dt": 0.01, "target": x}
    compiled = mm.track(arm.kinematics, q0, ctrl, control_loop="c", **kwargs)
    general = _general(monkeypatch, arm.kinematics, q0, ctrl, **kwargs)
    assert compiled.control_loop == "c"
    np.testing.assert_array_equal(compiled.q, general.q)
    ctrl = mm.ManipulabilityController(mode="main", damping=0.03)
    for loop in ("c", "python"):  # the general step's error, raised from both loops
        with pytest.raises(ValueError, match="current ellipsoid is not positive definite"):
            mm.track(arm.kinematics, q0, ctrl, n_steps=2, dt=0.01, desired=desired,
                     control_loop=loop)


def test_selection_by_argument_and_environment_variable(panda, monkeypatch):
    ctrl = mm.ManipulabilityController(mode="main")
    desired = mm.manipulability(panda.jacobian(Q_DESIRED))

    def run(**kwargs):
        return mm.track(panda.tip_kinematics, panda.q_home, ctrl, n_steps=3, dt=1e-3,
                        desired=desired, **kwargs).control_loop

    monkeypatch.delenv(compiled_loop.CONTROL_LOOP_ENV, raising=False)
    assert [run(), run(control_loop="c"), run(control_loop="python")] == ["c", "c", "python"]
    monkeypatch.setenv(compiled_loop.CONTROL_LOOP_ENV, "python")
    assert run() == "python"
    assert run(control_loop="auto") == "c"
    monkeypatch.setenv(compiled_loop.CONTROL_LOOP_ENV, "fast")
    with pytest.raises(ValueError, match="SPD_ENVS_CONTROL_LOOP must be one of"):
        run()
    with pytest.raises(ValueError, match="control_loop must be one of"):
        run(control_loop="cython")


@pytest.mark.parametrize("kwargs, reason", [
    ({"task": "full"}, "translation ellipsoid only"),
    ({"damping": 0.0}, "damped inverses only"),
    ({"mode": "secondary", "position_damping": 0.0}, "damped inverses only"),
])
def test_controllers_the_kernel_does_not_cover(panda, kwargs, reason, monkeypatch):
    """``auto`` runs them in numpy without a warning; ``c`` says why it cannot."""
    monkeypatch.delenv(compiled_loop.CONTROL_LOOP_ENV, raising=False)
    ctrl = mm.ManipulabilityController(**kwargs)
    task = kwargs.get("task", "translation")
    args = (panda.tip_kinematics, panda.q_home, ctrl)
    extra = {"n_steps": 3, "dt": 1e-3,
             "desired": mm.manipulability(panda.jacobian(Q_DESIRED), task=task),
             "target": panda.tip_position(panda.q_home)}
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        run = mm.track(*args, **extra)
    assert run.control_loop == "python"
    assert reason in run.control_loop_fallback
    with pytest.raises(compiled_loop.CompiledLoopUnavailable, match=reason):
        mm.track(*args, control_loop="c", **extra)


def test_fallback_without_a_compiler(panda, tmp_path, monkeypatch):
    """A fresh cache and no compiler: ``auto`` warns once and runs numpy, ``c`` refuses."""
    monkeypatch.setattr(native, "_loaded", {})
    monkeypatch.setattr(native, "_warned", set())
    monkeypatch.setenv(native.CACHE_DIR_ENV, str(tmp_path))
    monkeypatch.setenv("CC", str(tmp_path / "no-such-cc"))
    monkeypatch.delenv(compiled_loop.CONTROL_LOOP_ENV, raising=False)
    ctrl = mm.ManipulabilityController(mode="main")
    kwargs = {"n_steps": 20, "dt": 1e-3,
              "desired": mm.manipulability(panda.jacobian(Q_DESIRED))}
    with pytest.warns(UserWarning, match="compiled tracking step is unavailable .*no-such-cc"):
        auto = mm.track(panda.tip_kinematics, panda.q_home, ctrl, **kwargs)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # once per reason
        mm.track(panda.tip_kinematics, panda.q_home, ctrl, **kwargs)
    python = mm.track(panda.tip_kinematics, panda.q_home, ctrl, control_loop="python",
                      **kwargs)
    assert auto.control_loop == "python"
    assert "no-such-cc" in auto.control_loop_fallback
    assert python.control_loop_fallback is None
    np.testing.assert_array_equal(auto.q, python.q)
    with pytest.raises(compiled_loop.CompiledLoopUnavailable,
                       match="control_loop='c' was asked for, but .*no-such-cc"):
        mm.track(panda.tip_kinematics, panda.q_home, ctrl, control_loop="c", **kwargs)
    assert not list(tmp_path.glob("compiled_tracking-*"))
