"""Manipulability, its Jacobian and its tracking (spd_envs.robot.manipulability).

Reference values are independent of the module: finite differences of the
Jacobian and of M, numpy's pseudo-inverse and SVD, scipy's logm; the planar arm's
examples are those of Jaquier, Rozo, Caldwell & Calinon (IJRR 2021, code
``NoemieJaquier/Manipulability``: ``ManipulabilityTrackingMainTask.m`` and
``ManipulabilityTrackingSecondaryTask.m``), with their gains, steps and iterations.
"""

from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg

from spd_envs import manifold
from spd_envs.robot import manipulability as mm
from spd_envs.robot.planar import PlanarArm


def _rodrigues(axis: np.ndarray, angle: float) -> np.ndarray:
    k = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    return np.eye(3) + np.sin(angle) * k + (1 - np.cos(angle)) * k @ k


class SpatialChain:
    """A random revolute chain by the product of exponentials (test reference)."""

    def __init__(self, n: int, seed: int) -> None:
        rng = np.random.default_rng(seed)
        axes = rng.normal(size=(n, 3))
        self.axes = axes / np.linalg.norm(axes, axis=1, keepdims=True)
        self.points = np.cumsum(rng.uniform(-0.3, 0.3, size=(n, 3)), axis=0)
        self.tip = self.points[-1] + rng.uniform(-0.2, 0.2, size=3)

    def kinematics(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        rot, trans = np.eye(3), np.zeros(3)
        axes, points = [], []
        for a, p, angle in zip(self.axes, self.points, q):
            axes.append(rot @ a)
            points.append(rot @ p + trans)
            r = _rodrigues(a, angle)
            trans = rot @ (p - r @ p) + trans
            rot = rot @ r
        tip = rot @ self.tip + trans
        jac = np.zeros((6, len(q)))
        for i, (w, p) in enumerate(zip(axes, points)):
            jac[:3, i] = np.cross(w, tip - p)
            jac[3:, i] = w
        return tip, jac


def _central(f, q: np.ndarray, h: float = 1e-6) -> np.ndarray:
    cols = []
    for i in range(q.size):
        dq = np.zeros_like(q)
        dq[i] = h
        cols.append((f(q + dq) - f(q - dq)) / (2 * h))
    return np.stack(cols, axis=-1)


ARMS = [
    pytest.param(PlanarArm((4.0, 4.0, 4.0, 4.0)), id="planar-4"),
    pytest.param(SpatialChain(7, seed=1), id="spatial-7"),
    pytest.param(SpatialChain(5, seed=2), id="spatial-5"),
]


def test_spatial_chain_jacobian_is_the_derivative_of_its_tip():
    arm = SpatialChain(6, seed=3)
    q = np.random.default_rng(0).uniform(-1, 1, 6)
    np.testing.assert_allclose(_central(lambda x: arm.kinematics(x)[0], q),
                               arm.kinematics(q)[1][:3], atol=1e-8)


@pytest.mark.parametrize("arm", ARMS)
def test_jacobian_derivative_matches_finite_differences(arm):
    q = np.random.default_rng(4).uniform(-1.5, 1.5, _n(arm))
    numeric = _central(lambda x: arm.kinematics(x)[1], q)  # (6, n, n): [:, i, j] = dJ_i/dq_j
    np.testing.assert_allclose(mm.jacobian_derivative(arm.kinematics(q)[1]), numeric,
                               atol=1e-7)


def _n(arm) -> int:
    return arm.n_joints if isinstance(arm, PlanarArm) else arm.axes.shape[0]


@pytest.mark.parametrize("arm", ARMS)
@pytest.mark.parametrize("task", ["translation", "full", "rotation", (0, 2)])
@pytest.mark.parametrize("weighted", [False, True])
def test_manipulability_jacobian_matches_finite_differences_of_m(arm, task, weighted):
    n = _n(arm)
    rng = np.random.default_rng(5)
    q = rng.uniform(-1.5, 1.5, n)
    weights = rng.uniform(0.5, 2.0, n) if weighted else None

    def vec_m(x):
        return manifold.vec(mm.manipulability(arm.kinematics(x)[1], task=task, weights=weights))

    numeric = _central(vec_m, q)
    analytic = mm.manipulability_jacobian(arm.kinematics(q)[1], task=task, weights=weights)
    assert analytic.shape == numeric.shape
    np.testing.assert_allclose(analytic, numeric, atol=1e-6 * max(1.0, np.abs(numeric).max()))


def test_manipulability_definitions():
    arm = SpatialChain(7, seed=6)
    jac = arm.kinematics(np.full(7, 0.3))[1]
    w = np.linspace(1.0, 2.0, 7)
    np.testing.assert_allclose(mm.manipulability(jac), jac[:3] @ jac[:3].T)
    np.testing.assert_allclose(mm.manipulability(jac, task="full"), jac @ jac.T)
    np.testing.assert_allclose(mm.manipulability(jac, weights=w),
                               jac[:3] @ np.diag(w**2) @ jac[:3].T)
    batch = np.stack([jac, 2 * jac])
    assert mm.manipulability(batch).shape == (2, 3, 3)
    assert mm.manipulability_jacobian(batch).shape == (2, 6, 7)
    np.testing.assert_allclose(mm.manipulability_jacobian(batch)[1],
                               8 * mm.manipulability_jacobian(jac))  # cubic in J


def test_explicit_derivative_is_used():
    jac = SpatialChain(4, seed=7).kinematics(np.zeros(4))[1]
    zero = np.zeros((6, 4, 4))
    np.testing.assert_array_equal(mm.manipulability_jacobian(jac, derivative=zero), 0.0)


@pytest.mark.parametrize("shape", [(3, 7), (6, 7), (7, 3), (2, 6, 7)])
def test_damped_pinv_is_the_damped_svd_inverse(shape):
    a = np.random.default_rng(8).normal(size=shape)
    lam = 0.3
    u, s, vt = np.linalg.svd(a, full_matrices=False)
    ref = np.einsum("...ik,...k,...jk->...ij", np.swapaxes(vt, -1, -2), s / (s**2 + lam**2), u)
    np.testing.assert_allclose(mm._damped_pinv(a, lam), ref, atol=1e-12)


def test_tracking_error_forms():
    rng = np.random.default_rng(9)
    cur, des = manifold.random_spd(3, rng=rng), manifold.random_spd(3, rng=rng)
    half = scipy.linalg.sqrtm(cur).real
    inv_half = np.linalg.inv(half)
    log = half @ scipy.linalg.logm(inv_half @ des @ inv_half).real @ half
    np.testing.assert_allclose(mm.tracking_error(cur, des), manifold.vec(log), atol=1e-10)
    np.testing.assert_allclose(mm.tracking_error(cur, des, "euclidean"),
                               manifold.vec(des - cur), atol=1e-12)


# --------------------------------------------------------------------------- published examples

LINKS4 = (4.0, 4.0, 4.0, 4.0)


def _affine_invariant(a: np.ndarray, b: np.ndarray) -> float:
    inv_half = np.linalg.inv(scipy.linalg.sqrtm(a).real)
    return float(np.linalg.norm(scipy.linalg.logm(inv_half @ b @ inv_half).real, "fro"))


def test_planar_main_task_example_converges():
    """ManipulabilityTrackingMainTask.m, task 1: K_m = 3, dt = 0.01, 65 iterations."""
    arm = PlanarArm(LINKS4)
    desired = mm.manipulability(
        arm.geometric_jacobian([np.pi / 16, np.pi / 4, np.pi / 8, -np.pi / 8]), task="planar")
    ctrl = mm.ManipulabilityController(mode="main", gain=3.0, damping=0.0, task="planar")
    run = mm.track(arm.kinematics, [np.pi / 2, -np.pi / 6, -np.pi / 2, -np.pi / 2], ctrl,
                   n_steps=64, dt=0.01, desired=desired)
    d = run.distance
    assert d[0] == pytest.approx(_affine_invariant(desired, run.manipulability[0]))
    assert np.all(np.diff(d) < 0)
    # first-order convergence at rate K_m: d(t) ~ d(0) exp(-3 t) up to the Euler step
    assert d[-1] < d[0] * np.exp(-3.0 * 0.63) * 1.1
    assert d[-1] > d[0] * np.exp(-3.0 * 0.63) * 0.8


def test_planar_secondary_task_example_holds_the_tip():
    """ManipulabilityTrackingSecondaryTask.m, task 1: K_p = 8, K_m = 5, 50 iterations."""
    arm = PlanarArm(LINKS4)
    desired = np.array([[20.0, -40.0], [-40.0, 150.0]])
    q0 = np.array([-np.pi / 2, np.pi / 6, np.pi / 2, 1.4])
    ctrl = mm.ManipulabilityController(mode="secondary", gain=5.0, position_gain=8.0,
                                       damping=0.0, position_damping=0.0, task="planar",
                                       tip_task="planar")
    run = mm.track(arm.kinematics, q0, ctrl, n_steps=49, dt=0.01, desired=desired,
                   target=arm.kinematics(q0)[0])
    # the tip drifts by the Euler step only: 0.011 of a 16-long arm
    assert run.position_error.max() < 0.02
    assert run.distance[-1] < 0.5 * run.distance[0]


def test_joint_limits_are_respected_by_clamping():
    arm = SpatialChain(7, seed=10)
    rng = np.random.default_rng(11)
    q0 = rng.uniform(-0.2, 0.2, 7)
    desired = mm.manipulability(arm.kinematics(rng.uniform(-1, 1, 7))[1])
    lower, upper = q0 - 0.3, q0 + 0.3
    free = mm.ManipulabilityController(gain=3.0, damping=1e-3)
    limited = mm.ManipulabilityController(gain=3.0, damping=1e-3, lower=lower, upper=upper)
    runs = [mm.track(arm.kinematics, q0, c, n_steps=300, dt=0.01, desired=desired)
            for c in (free, limited)]
    assert np.any((runs[0].q < lower) | (runs[0].q > upper))  # the limits bind
    assert np.all(runs[1].q >= lower - 1e-12) and np.all(runs[1].q <= upper + 1e-12)
    assert runs[1].distance[-1] < runs[1].distance[0]


def test_posture_baseline_moves_only_in_the_nullspace():
    arm = SpatialChain(7, seed=12)
    q0 = np.full(7, 0.1)
    ctrl = mm.ManipulabilityController(mode="posture", rest_posture=np.zeros(7),
                                       posture_gain=2.0, position_damping=0.0)
    run = mm.track(arm.kinematics, q0, ctrl, n_steps=100, dt=0.01, target=arm.kinematics(q0)[0])
    assert run.position_error.max() < 1e-3
    assert np.linalg.norm(run.q[-1]) < np.linalg.norm(q0)


@pytest.mark.parametrize(("kwargs", "match"), [
    ({"mode": "tip"}, "mode"),
    ({"error": "frobenius"}, "error"),
    ({"gain": -1.0}, "gain"),
    ({"damping": -1e-3}, "damping"),
    ({"lower": [0.0]}, "together"),
    ({"lower": [1.0], "upper": [0.0]}, "lower < upper"),
    ({"mode": "posture"}, "rest_posture"),
    ({"task": "wrench"}, "task"),
])
def test_controller_refuses_bad_parameters(kwargs, match):
    with pytest.raises(ValueError, match=match):
        mm.ManipulabilityController(**kwargs)


def test_functions_refuse_bad_input():
    with pytest.raises(ValueError, match="jacobian must be geometric"):
        mm.manipulability(np.zeros((3, 7)))
    with pytest.raises(ValueError, match="weights"):
        mm.manipulability(np.ones((6, 3)), weights=[1.0, -1.0, 1.0])
    with pytest.raises(ValueError, match="distinct row indices"):
        mm.task_rows((0, 0))
    arm = PlanarArm((1.0, 1.0))
    with pytest.raises(ValueError, match="needs desired"):
        mm.track(arm.kinematics, [0.1, 0.2], mm.ManipulabilityController(task="planar"),
                 n_steps=2, dt=0.01)
    with pytest.raises(ValueError, match="needs target"):
        mm.track(arm.kinematics, [0.1, 0.2],
                 mm.ManipulabilityController(mode="secondary", task="planar"),
                 n_steps=2, dt=0.01, desired=np.eye(2))
    with pytest.raises(ValueError, match="q must have shape"):
        arm.forward([0.0])


@pytest.mark.parametrize("weighted", [False, True])
def test_running_sum_form_of_the_translation_jacobian_is_the_product_rule(weighted):
    arm = SpatialChain(7, seed=13)
    jac = arm.kinematics(np.random.default_rng(14).uniform(-1, 1, 7))[1]
    w = np.linspace(0.5, 2.0, 7) if weighted else None
    m, jm_t = mm._translation_ellipsoid(jac, None if w is None else w**2)
    np.testing.assert_allclose(jm_t.T, mm.manipulability_jacobian(jac, weights=w), atol=1e-12)
    np.testing.assert_allclose(m, mm.manipulability(jac, weights=w), atol=1e-15)
    np.testing.assert_array_equal(m, m.T)


def test_loop_log_map_is_the_package_log_map():
    rng = np.random.default_rng(15)
    for _ in range(5):
        a, b = manifold.random_spd(3, rng=rng), manifold.random_spd(3, rng=rng)
        np.testing.assert_allclose(mm._log_map(a, b), manifold.log_map(a, b), atol=1e-10)
