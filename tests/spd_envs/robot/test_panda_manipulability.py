"""Manipulability on the package's Panda: batched kinematics, J_m, main-task tracking.

References: MuJoCo's ``mj_jacSite`` (through PandaModel.jacobian), central finite
differences of M(q), and the affine-invariant distance from scipy's logm.
"""

from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg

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
