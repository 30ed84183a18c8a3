"""The Cartesian impedance controller: K is a physical stiffness, the damping is the
double diagonalization, the posture acts in the nullspace, gravity is compensated."""

import numpy as np
import pytest

mujoco = pytest.importorskip("mujoco")

from helpers import ROOT  # noqa: E402
from scipy.linalg import eigh, sqrtm  # noqa: E402
from scipy.spatial.transform import Rotation  # noqa: E402

from spd_envs.robot.impedance import (  # noqa: E402
    CartesianImpedance,
    double_diagonalization_damping,
    rotation_error,
)
from spd_envs.robot.kinematics import PandaModel, position_jacobian  # noqa: E402

ROTATION = Rotation.from_euler("xyz", [0.4, -0.7, 1.1]).as_matrix()
STIFFNESS = ROTATION @ np.diag([2000.0, 800.0, 200.0]) @ ROTATION.T


def _hold(arm, stiffness, force=np.zeros(3), seconds=3.0, q_null=None, **kwargs):
    """Hold the home tip pose under a static tip force; return the final tip pose."""
    m, d = arm.model, arm.data
    mujoco.mj_resetDataKeyframe(m, d, 0)
    mujoco.mj_forward(m, d)
    x0 = d.site_xpos[arm.site].copy()
    r0 = d.site_xmat[arm.site].reshape(3, 3).copy()
    ctrl = CartesianImpedance(m, arm.site, q_null=q_null, **kwargs)
    ctrl.set_stiffness(stiffness)
    for _ in range(int(round(seconds / m.opt.timestep))):
        mujoco.mj_step1(m, d)
        d.ctrl[:] = ctrl.torque(d, x0, r0)
        d.qfrc_applied[:] = position_jacobian(m, d, arm.site).T @ force
        mujoco.mj_step2(m, d)
    mujoco.mj_forward(m, d)
    return x0, r0, d.site_xpos[arm.site].copy(), d.site_xmat[arm.site].reshape(3, 3).copy()


@pytest.fixture(scope="module")
def arm():
    return PandaModel()


@pytest.mark.parametrize(
    "force",
    [[10.0, 0.0, 0.0], [0.0, 0.0, -10.0], list(10.0 * np.array([0.0, 1.0, 1.0]) / np.sqrt(2))],
    ids=["x", "-z", "y+z"],
)
def test_static_force_displaces_the_tip_by_k_inverse_f(arm, force):
    force = np.array(force)
    x0, r0, x, r = _hold(arm, STIFFNESS, force, update_every=10)
    expected = np.linalg.solve(STIFFNESS, force)
    assert np.linalg.norm(x - x0 - expected) <= 0.01 * np.linalg.norm(expected)
    # the displacement is not along the force: K is anisotropic and rotated
    cos = (x - x0) @ force / (np.linalg.norm(x - x0) * np.linalg.norm(force))
    assert cos < 0.97
    np.testing.assert_allclose(r, r0, atol=5e-4)


def test_full_cartesian_stiffness_couples_translation_and_rotation(arm):
    k6 = np.zeros((6, 6))
    k6[:3, :3] = STIFFNESS
    k6[3:, 3:] = 40.0 * np.eye(3)
    k6[0, 4] = k6[4, 0] = 60.0
    force = np.array([0.0, 0.0, -10.0])
    x0, r0, x, r = _hold(arm, k6, force, update_every=10)
    expected = np.linalg.solve(k6, np.r_[force, 0.0, 0.0, 0.0])
    measured = np.r_[x - x0, Rotation.from_matrix(r @ r0.T).as_rotvec()]
    assert np.linalg.norm(measured - expected) <= 0.01 * np.linalg.norm(expected)
    assert abs(measured[4]) > 5e-4  # the force tilts the tip through the coupling


def test_gravity_is_compensated(arm):
    x0, r0, x, r = _hold(arm, STIFFNESS, seconds=1.0)
    np.testing.assert_allclose(x, x0, atol=1e-6)
    np.testing.assert_allclose(r, r0, atol=1e-6)


def test_posture_moves_the_joints_in_the_nullspace_only(arm):
    q_null = arm.q_home + np.array([0.0, 0.0, 0.4, 0.0, 0.0, 0.0, 0.0])
    x0, _, x, _ = _hold(arm, STIFFNESS, seconds=1.0, q_null=q_null, nullspace_stiffness=20.0)
    moved = arm.data.qpos[:7] - arm.q_home
    assert np.abs(moved).max() > 0.05
    np.testing.assert_allclose(x, x0, atol=2e-4)


def test_update_every_changes_the_path_by_micrometres(arm):
    force = np.array([5.0, -5.0, 0.0])
    _, _, x1, _ = _hold(arm, STIFFNESS, force, seconds=0.3, update_every=1)
    _, _, x10, _ = _hold(arm, STIFFNESS, force, seconds=0.3, update_every=10)
    assert np.linalg.norm(x1 - x10) < 1e-5


def test_double_diagonalization_damps_each_generalized_mode():
    rng = np.random.default_rng(3)
    a = rng.normal(size=(6, 6))
    inertia = a @ a.T + 0.5 * np.eye(6)
    b = rng.normal(size=(6, 6))
    stiffness = b @ b.T * 100.0 + 10.0 * np.eye(6)
    zeta = 0.7
    damping = double_diagonalization_damping(stiffness, inertia, zeta)
    kappa, q = eigh(stiffness, inertia)  # Q^T Lambda Q = I, Q^T K Q = diag(kappa)
    np.testing.assert_allclose(q.T @ damping @ q, np.diag(2 * zeta * np.sqrt(kappa)), atol=1e-8)
    # with unit inertia it is 2 zeta sqrt(K)
    np.testing.assert_allclose(
        double_diagonalization_damping(stiffness, np.eye(6), zeta),
        2 * zeta * np.real(sqrtm(stiffness)), rtol=1e-9,
    )


def test_controller_damping_is_the_double_diagonalization_against_lambda(arm):
    m, d = arm.model, arm.data
    mujoco.mj_resetDataKeyframe(m, d, 0)
    mujoco.mj_forward(m, d)
    ctrl = CartesianImpedance(m, arm.site)
    ctrl.set_stiffness(STIFFNESS)
    ctrl.torque(d, d.site_xpos[arm.site].copy(), d.site_xmat[arm.site].reshape(3, 3).copy())
    lam = arm.cartesian_inertia(arm.q_home)
    np.testing.assert_allclose(ctrl.inertia, lam, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(
        ctrl.damping, double_diagonalization_damping(ctrl.stiffness, lam), rtol=1e-8, atol=1e-9
    )


def test_rotation_error_is_the_rotation_vector():
    rng = np.random.default_rng(5)
    for _ in range(5):
        r_d, r = Rotation.random(2, random_state=rng).as_matrix()
        np.testing.assert_allclose(
            rotation_error(r_d, r), Rotation.from_matrix(r_d @ r.T).as_rotvec(), atol=1e-9
        )


def test_bad_stiffness_is_refused(arm):
    ctrl = CartesianImpedance(arm.model, arm.site)
    with pytest.raises(ValueError, match="positive definite"):
        ctrl.set_stiffness(np.diag([100.0, -1.0, 100.0]))
    with pytest.raises(ValueError, match="finite"):
        ctrl.set_stiffness(np.full((3, 3), np.nan))
    with pytest.raises(ValueError, match="symmetric"):
        ctrl.set_stiffness(np.array([[100.0, 5.0, 0], [0, 100.0, 0], [0, 0, 100.0]]))
    with pytest.raises(ValueError, match="rotational_stiffness"):
        CartesianImpedance(arm.model, arm.site, rotational_stiffness=-1.0)
    with pytest.raises(ValueError, match="update_every"):
        CartesianImpedance(arm.model, arm.site, update_every=0)
    ctrl = CartesianImpedance(arm.model, arm.site)
    with pytest.raises(RuntimeError, match="set_stiffness"):
        ctrl.torque(arm.data, np.zeros(3), np.eye(3))


@pytest.mark.docs
def test_docs_example_reaches_its_goal():

    page = (ROOT / "docs" / "robot.md").read_text()
    code = page.split("## The controller")[1].split("```python\n")[1].split("```")[0]
    scope = {}
    exec(code, scope)
    d, arm = scope["d"], scope["arm"]
    np.testing.assert_allclose(d.site_xpos[arm.site], scope["goal"], atol=1e-4)
