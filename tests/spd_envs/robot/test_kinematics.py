"""The Panda model and the kinematics module: published parameters, Jacobians
against finite differences, the Cartesian inertia against its definition."""

import numpy as np
import pytest

mujoco = pytest.importorskip("mujoco")


from helpers import ROOT  # noqa: E402

from spd_envs.robot import kinematics as kin  # noqa: E402
from spd_envs.robot.kinematics import PandaModel  # noqa: E402

RNG = np.random.default_rng(20)


@pytest.fixture(scope="module")
def arm():
    return PandaModel()


def _configs(arm, n=4):
    """The home pose and random configurations well inside the joint limits."""
    lo, hi = arm.q_min, arm.q_max
    mid, half = 0.5 * (lo + hi), 0.5 * (hi - lo)
    return [arm.q_home] + [mid + 0.6 * half * RNG.uniform(-1, 1, 7) for _ in range(n)]


def _rotation_log(rot):
    """Axis-angle vector of a rotation matrix (angle < pi), from scipy."""
    from scipy.spatial.transform import Rotation

    return Rotation.from_matrix(rot).as_rotvec()


def test_model_has_the_published_parameters(arm):
    m = arm.model
    assert (m.nq, m.nv, m.nu) == (7, 7, 7)
    assert np.sum(m.body_mass) == pytest.approx(16.691901, abs=1e-6)
    np.testing.assert_array_equal(m.dof_damping, np.ones(7))
    np.testing.assert_array_equal(m.dof_armature, np.full(7, 0.1))
    np.testing.assert_allclose(arm.torque_limit, [87, 87, 87, 87, 12, 12, 12])
    np.testing.assert_allclose(arm.q_min, [-2.8973, -1.7628, -2.8973, -3.0718, -2.8973, -0.0175,
                                           -2.8973])
    np.testing.assert_allclose(arm.q_max, [2.8973, 1.7628, 2.8973, -0.0698, 2.8973, 3.7525,
                                           2.8973])
    assert m.opt.integrator == mujoco.mjtIntegrator.mjINT_IMPLICIT
    # no geom collides: the arm's links carry no collision shapes (envs add the tool)
    assert not np.any(m.geom_contype | m.geom_conaffinity)


def test_tip_is_a_tenth_of_a_metre_past_the_flange(arm):
    flange = kin.site_id(arm.model, "attachment_site")
    for q in _configs(arm, 2):
        arm.forward(q)
        along = arm.data.site_xmat[flange].reshape(3, 3)[:, 2]
        np.testing.assert_allclose(
            arm.data.site_xpos[arm.site], arm.data.site_xpos[flange] + 0.1 * along, atol=1e-12
        )


def test_home_pose_points_the_tool_down(arm):
    rot = arm.tip_rotation(arm.q_home)
    np.testing.assert_allclose(rot[:, 2], [0, 0, -1], atol=1e-4)
    np.testing.assert_allclose(arm.tip_position(arm.q_home), [0.5545, 0.0, 0.5245], atol=1e-3)


@pytest.mark.parametrize("k", range(5))
def test_jacobian_matches_finite_differences(arm, k):
    q = _configs(arm)[k]
    jac = arm.jacobian(q)
    h = 1e-6
    for i in range(7):
        dq = np.zeros(7)
        dq[i] = h
        dx = (arm.tip_position(q + dq) - arm.tip_position(q - dq)) / (2 * h)
        rot_plus, rot_minus = arm.tip_rotation(q + dq), arm.tip_rotation(q - dq)
        omega = _rotation_log(rot_plus @ rot_minus.T) / (2 * h)
        np.testing.assert_allclose(jac[:3, i], dx, atol=1e-8)
        np.testing.assert_allclose(jac[3:, i], omega, atol=1e-8)
    np.testing.assert_array_equal(arm.position_jacobian(q), jac[:3])


def test_cartesian_inertia_is_its_definition(arm):
    for q in _configs(arm):
        jac, mass = arm.jacobian(q), arm.mass_matrix(q)
        expected = np.linalg.inv(jac @ np.linalg.inv(mass) @ jac.T)
        np.testing.assert_allclose(arm.cartesian_inertia(q), expected, rtol=1e-9, atol=1e-9)
        jp = jac[:3]
        expected3 = np.linalg.inv(jp @ np.linalg.inv(mass) @ jp.T)
        np.testing.assert_allclose(
            arm.cartesian_inertia(q, translational=True), expected3, rtol=1e-9, atol=1e-12
        )
        damped = np.linalg.inv(jp @ np.linalg.inv(mass) @ jp.T + 0.01**2 * np.eye(3))
        np.testing.assert_allclose(
            arm.cartesian_inertia(q, translational=True, damping=0.01), damped, rtol=1e-9
        )


def test_mass_matrix_is_symmetric_positive_definite_and_gives_kinetic_energy(arm):
    for q in _configs(arm):
        mass = arm.mass_matrix(q)
        np.testing.assert_allclose(mass, mass.T, atol=1e-14)
        assert np.linalg.eigvalsh(mass)[0] > 0
        qd = RNG.normal(size=7)
        arm.forward(q, qd)
        energy = np.empty(2)
        mujoco.mj_energyPos(arm.model, arm.data)
        mujoco.mj_energyVel(arm.model, arm.data)
        energy[:] = arm.data.energy
        assert energy[1] == pytest.approx(0.5 * qd @ mass @ qd, rel=1e-10)


def test_bias_at_rest_is_the_gradient_of_the_potential_energy(arm):
    h = 1e-6

    def potential(q):
        arm.forward(q)
        return float(np.sum(arm.model.body_mass * -arm.model.opt.gravity[2]
                            * arm.data.xipos[:, 2]))

    for q in _configs(arm, 2):
        grad = np.array([
            (potential(q + h * e) - potential(q - h * e)) / (2 * h) for e in np.eye(7)
        ])
        np.testing.assert_allclose(arm.bias_forces(q), grad, atol=1e-6)


def test_bias_with_velocity_holds_the_coriolis_terms(arm):
    q = _configs(arm)[1]
    qd = RNG.normal(size=7)
    # Coriolis and centrifugal torques are quadratic in the velocity
    c1 = arm.bias_forces(q, qd) - arm.bias_forces(q)
    c2 = arm.bias_forces(q, 2 * qd) - arm.bias_forces(q)
    assert np.abs(c1).max() > 1e-3
    np.testing.assert_allclose(c2, 4 * c1, rtol=1e-9, atol=1e-12)


def test_damped_pinv():
    jac = RNG.normal(size=(3, 7))
    np.testing.assert_allclose(kin.damped_pinv(jac, 0.0), np.linalg.pinv(jac), atol=1e-12)
    u, s, vt = np.linalg.svd(jac, full_matrices=False)
    lam = 0.3
    expected = vt.T @ np.diag(s / (s**2 + lam**2)) @ u.T
    np.testing.assert_allclose(kin.damped_pinv(jac, lam), expected, atol=1e-12)
    with pytest.raises(ValueError, match="damping"):
        kin.damped_pinv(jac, -1.0)
    with pytest.raises(ValueError, match="2-D"):
        kin.damped_pinv(np.ones(3))


def test_dynamically_consistent_pinv_is_a_right_inverse_that_decouples(arm):
    q = _configs(arm)[2]
    jac, mass = arm.jacobian(q), arm.mass_matrix(q)
    jbar = kin.dynamically_consistent_pinv(jac, mass)
    np.testing.assert_allclose(jac @ jbar, np.eye(6), atol=1e-9)
    null = np.eye(7) - jac.T @ jbar.T
    tau0 = RNG.normal(size=7)
    # a nullspace torque gives no task acceleration: J M^-1 N^T tau0 = 0
    np.testing.assert_allclose(jac @ np.linalg.solve(mass, null @ tau0), 0.0, atol=1e-9)


def _write(tmp_path, text, name="arm.xml"):
    path = tmp_path / name
    path.write_text(text)
    return path


def test_model_xml_accepts_a_users_copy(tmp_path):
    path = _write(tmp_path, kin.default_model_path().read_text())
    arm = PandaModel(path)
    assert arm.path == str(path)
    np.testing.assert_array_equal(arm.q_home, PandaModel().q_home)


def test_model_xml_errors_name_the_file_and_reason(tmp_path):
    with pytest.raises(ValueError, match=r"missing\.xml.*no such file"):
        PandaModel(tmp_path / "missing.xml")
    bad = _write(tmp_path, "<mujoco><worldbody><body></mujoco>", "broken.xml")
    with pytest.raises(ValueError, match=r"broken\.xml.*could not compile"):
        PandaModel(bad)
    two = _write(tmp_path, """<mujoco><worldbody><body><joint/><geom size=".1"/>
        <body><joint/><geom size=".1"/></body></body></worldbody></mujoco>""", "two.xml")
    with pytest.raises(ValueError, match=r"two\.xml.*7 hinge joints; found 2"):
        PandaModel(two)
    servo = kin.default_model_path().read_text().replace(
        '<motor class="panda" name="actuator1" joint="joint1"/>',
        '<position class="panda" name="actuator1" joint="joint1" kp="4500"/>',
    )
    with pytest.raises(ValueError, match=r"servo\.xml.*'actuator1' is not a torque motor"):
        PandaModel(_write(tmp_path, servo, "servo.xml"))
    with pytest.raises(ValueError, match=r"no site named 'tcp'.*'tip'"):
        PandaModel(tip_site="tcp")


def test_compiled_model_and_bad_configuration():
    arm = PandaModel(model=kin.load_model())
    assert arm.site == kin.site_id(arm.model, "tip")
    with pytest.raises(ValueError, match=r"q must be a finite \(7,\) array"):
        arm.jacobian(np.zeros(6))
    with pytest.raises(ValueError, match="q must be a finite"):
        arm.jacobian(np.full(7, np.nan))


@pytest.mark.docs
def test_docs_and_docstring_examples_run():
    import doctest

    page = ROOT / "docs" / "robot.md"
    result = doctest.testfile(str(page), module_relative=False, optionflags=doctest.ELLIPSIS)
    assert result.attempted > 0 and result.failed == 0
    result = doctest.testmod(kin)
    assert result.attempted > 0 and result.failed == 0
