"""The planar arm: its planar and spatial forms agree, and the posture resolution holds."""

from __future__ import annotations

import numpy as np
import pytest

from spd_envs.robot import planar
from spd_envs.robot.planar import PlanarArm


@pytest.mark.parametrize("lengths", [(0.7, 0.6, 0.5), (4.0, 4.0, 4.0, 4.0), (1.0, 2.0)])
def test_planar_hand_is_the_first_rows_of_the_spatial_form(lengths):
    arm = PlanarArm(lengths)
    rng = np.random.default_rng(len(lengths))
    for q in rng.uniform(-2, 2, size=(4, len(lengths))):
        tip, jac = arm.kinematics(q)
        np.testing.assert_allclose(arm.forward(q), tip[:2], atol=1e-12)
        assert tip[2] == 0.0
        np.testing.assert_allclose(arm.jacobian(q), jac[:2], atol=1e-12)
        np.testing.assert_array_equal(jac[5], 1.0)
        np.testing.assert_allclose(arm.manipulability(q), jac[:2] @ jac[:2].T, atol=1e-12)
    # batched planar forms: one row per configuration
    qs = rng.uniform(-2, 2, size=(3, len(lengths)))
    np.testing.assert_allclose(arm.jacobian(qs), np.stack([arm.jacobian(q) for q in qs]))


def test_posture_resolution_of_a_four_link_arm_reaches_the_stationary_point():
    arm = PlanarArm((0.5, 0.5, 0.4, 0.3), rest_posture=(0.2, 0.8, 0.6, 0.4))
    angle = np.linspace(0.0, np.pi / 2, 30)
    targets = np.stack([0.9 + 0.1 * np.cos(angle), 0.5 + 0.1 * np.sin(angle)], axis=-1)[None]
    q, residual = arm.inverse_kinematics(targets)
    assert residual.max() < 1e-9
    np.testing.assert_allclose(arm.forward(q[0]), targets[0], atol=1e-9)
    # stationary: the posture gradient has no component in the null space of J
    jac = arm.jacobian(q[0])
    grad = np.asarray(arm.rest_posture) - q[0]
    null = grad - (np.linalg.pinv(jac) @ (jac @ grad[..., None]))[..., 0]
    assert np.abs(null).max() < 1e-8


def test_the_three_link_arm_rests_in_the_drawing_posture_and_others_need_one():
    assert PlanarArm().rest_posture == planar.DRAWING_REST_POSTURE
    arm = PlanarArm((1.0, 1.0))
    assert arm.rest_posture is None
    with pytest.raises(ValueError, match="needs rest_posture"):
        arm.inverse_kinematics(np.ones((1, 2, 2)))
    with pytest.raises(ValueError, match="rest_posture must be 2 finite angles"):
        PlanarArm((1.0, 1.0), rest_posture=(0.1, 0.2, 0.3))
    with pytest.raises(ValueError, match="link_lengths must be a sequence"):
        PlanarArm(())


def test_the_old_import_path_is_the_same_class():
    from evaluation.datasets import lasa

    assert lasa.PlanarArm is PlanarArm
