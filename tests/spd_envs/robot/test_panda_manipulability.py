"""Manipulability on the package's Panda: batched kinematics, J_m, main-task tracking.

References: MuJoCo's ``mj_jacSite`` (through PandaModel.jacobian), central finite
differences of M(q), and the affine-invariant distance from scipy's logm.
"""

from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg
from helpers import TRACKING_LAWS

pytest.importorskip("mujoco")

from spd_envs import manifold  # noqa: E402
from spd_envs.robot import manipulability as mm  # noqa: E402
from spd_envs.robot.kinematics import BatchKinematics, PandaModel, damped_pinv  # noqa: E402


@pytest.fixture(scope="module")
def panda() -> PandaModel:
    return PandaModel()


def _configs(panda: PandaModel, n: int, seed: int) -> np.ndarray:
    return np.random.default_rng(seed).uniform(panda.q_min, panda.q_max, (n, 7))


def test_batch_kinematics_is_mujoco(panda):
    q = _configs(panda, 20, 0)
    tips, jacs = BatchKinematics(panda.model, panda.site)(q)
    for k in range(q.shape[0]):
        np.testing.assert_allclose(tips[k], panda.tip_position(q[k]), atol=1e-12)
        np.testing.assert_allclose(jacs[k], panda.jacobian(q[k]), atol=1e-12)
        x, jac = panda.tip_kinematics(q[k])
        np.testing.assert_allclose(x, tips[k], atol=1e-12)
        np.testing.assert_allclose(jac, jacs[k], atol=1e-12)


def test_batch_kinematics_refuses_bad_input(panda):
    with pytest.raises(ValueError, match=r"\(B, nq\)"):
        BatchKinematics(panda.model, panda.site)(np.zeros(7))
    with pytest.raises(ValueError, match=r"\(7,\)"):
        panda.tip_kinematics(np.zeros(6))


@pytest.mark.parametrize("task", ["translation", "full"])
def test_manipulability_jacobian_of_the_panda_matches_finite_differences(panda, task):
    for q in _configs(panda, 3, 1):
        def vec_m(x, task=task):
            return manifold.vec(mm.manipulability(panda.jacobian(x), task=task))

        h = 1e-6
        numeric = np.stack([(vec_m(q + h * e) - vec_m(q - h * e)) / (2 * h)
                            for e in np.eye(7)], axis=-1)
        np.testing.assert_allclose(mm.manipulability_jacobian(panda.jacobian(q), task=task),
                                   numeric, atol=1e-7)


def test_loop_inverse_is_the_kinematics_damped_inverse(panda):
    jm = mm.manipulability_jacobian(panda.jacobian(panda.q_home))
    np.testing.assert_allclose(mm._damped_pinv(jm, 1e-3), damped_pinv(jm, 1e-3), atol=1e-10)


def test_joint_seven_cannot_change_the_tip_ellipsoid(panda):
    """The tip is on the flange axis: J_m's last column is zero, 6 joints for 6 entries."""
    for q in _configs(panda, 3, 2):
        jm = mm.manipulability_jacobian(panda.jacobian(q))
        assert np.abs(jm[:, 6]).max() < 1e-12
        assert np.abs(jm[:, :6]).max(axis=0).min() > 1e-3


def test_main_task_on_the_panda_converges_with_the_damped_inverse(panda):
    """From an affine-invariant distance of 2.0 to below 0.01 in 3 s at 1 kHz."""
    q0 = panda.q_home
    q_d = np.array([-0.641, -0.050, 0.165, -1.031, 0.882, 1.672, 0.058])
    desired = mm.manipulability(panda.jacobian(q_d))
    ctrl = mm.ManipulabilityController(mode="main", gain=3.0, damping=1e-3,
                                       lower=panda.q_min, upper=panda.q_max)
    run = mm.track(panda.tip_kinematics, q0, ctrl, n_steps=3000, dt=1e-3, desired=desired)
    inv_half = np.linalg.inv(scipy.linalg.sqrtm(desired).real)
    final = np.linalg.norm(scipy.linalg.logm(inv_half @ run.manipulability[-1] @ inv_half).real)
    assert run.distance[0] == pytest.approx(2.0, abs=0.01)
    assert final == pytest.approx(run.distance[-1], rel=1e-6)
    assert final < 0.01
    assert np.all(run.q >= panda.q_min) and np.all(run.q <= panda.q_max)


# ------------------------------------------------------------------ the fast loop

_LAWS = TRACKING_LAWS


@pytest.mark.parametrize("law", _LAWS, ids=lambda law: "-".join(law.values()))
@pytest.mark.parametrize("weighted", [False, True])
def test_fast_step_is_the_general_step(panda, law, weighted):
    """_TranslationStepper (mju_* products, in place) against the controller's numpy step."""
    rng = np.random.default_rng(7)
    weights = rng.uniform(0.5, 2.0, 7) if weighted else None
    ctrl = mm.ManipulabilityController(**law, gain=10.0, damping=0.03, weights=weights,
                                       rest_posture=panda.q_home)
    step = mm._TranslationStepper(ctrl, 7)
    desired = mm.manipulability(panda.jacobian(_configs(panda, 1, 8)[0]), weights=weights)
    for q in _configs(panda, 5, 9):
        x, jac = panda.tip_kinematics(q)
        target, velocity = x + rng.normal(0, 0.01, 3), rng.normal(0, 0.1, 3)
        want, m_want = ctrl._step(q, jac, desired, x, target, velocity, 1e-3)
        got, m_got = step(q, jac, desired, x, target, velocity, 1e-3)
        np.testing.assert_allclose(m_got, m_want, rtol=1e-13, atol=1e-15)
        np.testing.assert_allclose(got, want, rtol=1e-9, atol=1e-9 * np.abs(want).max())


@pytest.mark.parametrize("law", _LAWS, ids=lambda law: "-".join(law.values()))
def test_fast_loop_is_the_general_loop_at_the_joint_limits(panda, law, monkeypatch):
    """track with and without MuJoCo's routines, limits close enough to clamp joints.

    Damped (0.03) and short (200 steps), where round-off does not grow into the
    trajectory; the clamped steps go through the general step in both.
    """
    q0 = panda.q_home
    lower, upper = q0 - 0.02, q0 + 0.02
    ctrl = mm.ManipulabilityController(**law, gain=10.0, damping=0.03, rest_posture=q0 + 0.5,
                                       lower=lower, upper=upper)
    desired = mm.manipulability(panda.jacobian(np.asarray(
        [-0.641, -0.050, 0.165, -1.031, 0.882, 1.672, 0.058])))
    x0 = panda.tip_position(q0)
    target = x0 + 0.02 * np.sin(np.linspace(0, np.pi, 200))[:, None] * np.array([0, 1, 1])
    extra = {} if law["mode"] == "main" else {"target": target}
    fast = mm.track(panda.tip_kinematics, q0, ctrl, n_steps=200, dt=1e-3, desired=desired,
                    **extra)
    monkeypatch.setattr(mm, "mujoco", None)
    general = mm.track(panda.tip_kinematics, q0, ctrl, n_steps=200, dt=1e-3,
                       desired=desired, **extra)
    clamped = np.isclose(general.q, lower, atol=1e-12) | np.isclose(general.q, upper, atol=1e-12)
    assert clamped.any()
    np.testing.assert_allclose(fast.q, general.q, rtol=0, atol=1e-9)
    np.testing.assert_allclose(fast.manipulability, general.manipulability, rtol=1e-9)


def test_fast_loop_refuses_a_singular_tip_jacobian():
    """A planar arm under the translation tip task: J J^T has an exactly zero pivot.

    The in-place step must hand such a step to the general step (pseudo-inverse
    projector), not divide by the zero pivot.
    """
    from spd_envs.robot.planar import PlanarArm

    arm = PlanarArm((4.0, 4.0, 4.0, 4.0))
    q0 = np.array([-np.pi / 2, np.pi / 6, np.pi / 2, 1.4])
    x0 = arm.kinematics(q0)[0]
    ctrl = mm.ManipulabilityController(mode="posture", rest_posture=q0 + 0.3, damping=0.03)
    fast = mm.track(arm.kinematics, q0, ctrl, n_steps=20, dt=0.01, target=x0)
    stepper = mm._TranslationStepper(ctrl, 4)
    x, jac = arm.kinematics(q0)
    want = ctrl._step(q0, jac, None, x, x0, None, 0.01)[0]
    np.testing.assert_array_equal(stepper(q0, jac, None, x, x0, None, 0.01)[0], want)
    assert np.all(np.isfinite(fast.q))
    assert np.abs(fast.q[-1] - q0).max() > 0.01  # it moved towards the posture
