"""Kinematics and dynamics of the arm: tip pose, Jacobians, mass matrix, Cartesian inertia.

The one module of the package that reads these quantities from MuJoCo. Two
layers:

- free functions of ``(model, data, site)`` that read a state MuJoCo has
  already computed (after :func:`mujoco.mj_forward`, or :func:`mujoco.mj_step1`
  inside a control loop), so that a controller pays for no second forward pass;
- :class:`PandaModel`, which owns a model and its data and evaluates the same
  quantities at a joint configuration ``q`` given as an argument (for
  manipulability, inverse kinematics, tests).

Conventions: the 6 x n Jacobian stacks the translational rows over the
rotational ones, :math:`[\\dot x; \\omega] = J(q) \\dot q`, both in the world
frame; the tip is a site of the model (``"tip"``, 0.1 m past the flange, in the
package's Panda). Needs the ``robot`` extra (MuJoCo).
"""

from __future__ import annotations

import os
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

try:
    import mujoco
except ImportError as exc:  # pragma: no cover - exercised only without the extra
    from spd_envs._extras import install_hint

    raise ImportError(f"spd_envs.robot needs MuJoCo: {install_hint('robot')}") from exc

__all__ = [
    "BatchKinematics",
    "N_JOINTS",
    "TIP_SITE",
    "PandaModel",
    "bias_forces",
    "cartesian_inertia",
    "damped_pinv",
    "default_model_path",
    "dynamically_consistent_pinv",
    "jacobian",
    "load_model",
    "mass_matrix",
    "position_jacobian",
    "site_id",
    "tip_position",
    "tip_rotation",
]

#: Joints of the arm (hinges, in kinematic order, the model's first degrees of freedom).
N_JOINTS = 7
#: Name of the tool tip site in the package's model.
TIP_SITE = "tip"


def default_model_path() -> Path:
    """Path of the package's mesh-free Panda (``spd_envs/robot/assets/panda.xml``)."""
    return Path(str(resources.files("spd_envs.robot").joinpath("assets", "panda.xml")))


def load_model(model_xml: str | os.PathLike[str] | None = None) -> mujoco.MjModel:
    """Compile an arm model, the package's Panda by default.

    Parameters
    ----------
    model_xml : path-like, optional
        An MJCF file of a 7-joint arm whose first 7 degrees of freedom are
        hinge joints driven by 7 torque motors (a Menagerie checkout's
        ``panda_nohand.xml`` after its position servos are replaced, for example).

    Raises
    ------
    ValueError
        If the file does not exist, MuJoCo cannot compile it, or it is not such
        an arm; the message names the file and the reason.
    """
    path = default_model_path() if model_xml is None else Path(os.fspath(model_xml))
    if not path.is_file():
        raise ValueError(
            f"model_xml {str(path)!r}: no such file (pass the path of an MJCF model, "
            "or None for the package's Panda)"
        )
    try:
        model = mujoco.MjModel.from_xml_path(str(path))
    except ValueError as exc:
        raise ValueError(f"model_xml {str(path)!r}: MuJoCo could not compile it: {exc}") from None
    check_arm(model, path)
    return model


def check_arm(model: mujoco.MjModel, path: str | os.PathLike[str] = "<model>") -> None:
    """Refuse a model that is not a 7-joint torque-driven arm, naming ``path`` and the reason."""
    name = str(path)
    hinges = [j for j in range(model.njnt) if model.jnt_type[j] == mujoco.mjtJoint.mjJNT_HINGE]
    if len(hinges) < N_JOINTS or model.nv < N_JOINTS:
        raise ValueError(
            f"model_xml {name!r}: expected an arm with {N_JOINTS} hinge joints; found "
            f"{len(hinges)} hinge joints and {model.nv} degrees of freedom"
        )
    if any(int(model.jnt_dofadr[j]) != i for i, j in enumerate(hinges[:N_JOINTS])):
        raise ValueError(
            f"model_xml {name!r}: the arm's {N_JOINTS} hinge joints must be the model's first "
            "degrees of freedom (define the arm before any free body)"
        )
    if model.nu < N_JOINTS:
        raise ValueError(
            f"model_xml {name!r}: expected {N_JOINTS} actuators (torque motors on the arm's "
            f"joints); found {model.nu}"
        )
    for a in range(N_JOINTS):
        joint = int(model.actuator_trnid[a, 0])
        motor = (
            model.actuator_trntype[a] == mujoco.mjtTrn.mjTRN_JOINT
            and joint == hinges[a]
            and model.actuator_biastype[a] == mujoco.mjtBias.mjBIAS_NONE
            and model.actuator_dyntype[a] == mujoco.mjtDyn.mjDYN_NONE
            and model.actuator_gainprm[a, 0] == 1.0
            and np.all(model.actuator_gear[a, 1:] == 0.0)
            and model.actuator_gear[a, 0] == 1.0
        )
        if not motor:
            actuator = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_ACTUATOR, a) or str(a)
            raise ValueError(
                f"model_xml {name!r}: actuator {actuator!r} is not a torque motor on joint "
                f"{a + 1} (expected <motor joint=...> with gear 1, in joint order; a "
                "position servo as in Menagerie's panda.xml must be replaced)"
            )


def site_id(model: mujoco.MjModel, site: str | int, *, path: str = "<model>") -> int:
    """Index of ``site`` (a name or an index), with an error naming the model file."""
    if isinstance(site, (int, np.integer)) and not isinstance(site, bool):
        if not 0 <= int(site) < model.nsite:
            raise ValueError(f"site index {site} out of range: the model has {model.nsite} sites")
        return int(site)
    if not isinstance(site, str):
        raise TypeError(f"site must be a site name or index; found {type(site).__name__}")
    index = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, site)
    if index < 0:
        names = [mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_SITE, i) for i in range(model.nsite)]
        raise ValueError(
            f"model_xml {path!r}: no site named {site!r} (the tool tip); the model's sites are "
            f"{names} (pass tip_site= one of them, or add a <site> at the tool tip)"
        )
    return index


# ---------------------------------------------------------------------------
# Quantities of a computed state (after mj_forward or mj_step1)
# ---------------------------------------------------------------------------


def tip_position(model: mujoco.MjModel, data: mujoco.MjData, site: int) -> NDArray[np.float64]:
    """World position :math:`x(q)` of ``site`` (m), shape ``(3,)``."""
    return data.site_xpos[site].copy()


def tip_rotation(model: mujoco.MjModel, data: mujoco.MjData, site: int) -> NDArray[np.float64]:
    """World orientation :math:`R(q)` of ``site`` (columns: its axes), shape ``(3, 3)``."""
    return data.site_xmat[site].reshape(3, 3).copy()


def jacobian(model: mujoco.MjModel, data: mujoco.MjData, site: int) -> NDArray[np.float64]:
    """Geometric Jacobian of ``site``, shape ``(6, nv)``.

    .. math:: \\begin{bmatrix} \\dot x \\\\ \\omega \\end{bmatrix} = J(q) \\dot q,

    translation rows (m/rad) over rotation rows, world frame (``mj_jacSite``).
    """
    jac = np.empty((6, model.nv))
    mujoco.mj_jacSite(model, data, jac[:3], jac[3:], site)
    return jac


def position_jacobian(
    model: mujoco.MjModel, data: mujoco.MjData, site: int
) -> NDArray[np.float64]:
    """Translational Jacobian :math:`J_p = \\partial x / \\partial q` of ``site``, ``(3, nv)``."""
    jac = np.empty((3, model.nv))
    mujoco.mj_jacSite(model, data, jac, None, site)
    return jac


def mass_matrix(model: mujoco.MjModel, data: mujoco.MjData) -> NDArray[np.float64]:
    """Joint-space mass matrix :math:`M(q)` (with the joints' armature), ``(nv, nv)``."""
    out = np.empty((model.nv, model.nv))
    mujoco.mj_fullM(model, out, data.qM)
    return out


def bias_forces(model: mujoco.MjModel, data: mujoco.MjData) -> NDArray[np.float64]:
    """Bias forces :math:`c(q, \\dot q) + g(q)` (Coriolis, centrifugal, gravity), ``(nv,)``.

    MuJoCo's ``qfrc_bias``: the torques that hold the arm still against gravity
    and cancel the velocity product terms. Needs the velocity stage
    (``mj_forward`` or ``mj_step1``).
    """
    return data.qfrc_bias.copy()


def cartesian_inertia(
    model: mujoco.MjModel,
    data: mujoco.MjData,
    site: int,
    *,
    translational: bool = False,
    damping: float = 0.0,
) -> NDArray[np.float64]:
    """Cartesian (operational-space) inertia of ``site``.

    .. math:: \\Lambda(q) = \\big(J M^{-1} J^T + \\lambda^2 I\\big)^{-1}

    with :math:`J` the 6 x n Jacobian (the 3 x n translational one when
    ``translational``) and :math:`\\lambda` = ``damping`` (0: the exact
    inverse, which exists away from singular configurations). ``M^{-1} J^T`` is
    solved with MuJoCo's factorization of :math:`M` (``mj_solveM``).
    """
    jac = position_jacobian(model, data, site) if translational else jacobian(model, data, site)
    return _inertia_from(model, data, jac, damping)


def _inertia_from(
    model: mujoco.MjModel, data: mujoco.MjData, jac: NDArray[np.float64], damping: float
) -> NDArray[np.float64]:
    minv_jt = np.empty_like(jac)
    mujoco.mj_solveM(model, data, minv_jt, jac)
    inv = jac @ minv_jt.T
    if damping:
        inv[np.diag_indices_from(inv)] += damping * damping
    out = np.linalg.inv(inv)
    return 0.5 * (out + out.T)


def damped_pinv(jac: ArrayLike, damping: float = 1e-3) -> NDArray[np.float64]:
    """Damped least-squares pseudo-inverse (Nakamura and Hanafusa; Wampler).

    .. math:: J^{+}_{\\lambda} = J^T (J J^T + \\lambda^2 I)^{-1}

    ``damping`` is :math:`\\lambda` (in the units of ``J``'s entries; the
    default 1e-3 changes ``J^+`` by a relative :math:`(\\lambda / \\sigma)^2`
    for singular values :math:`\\sigma \\gg \\lambda` and bounds its norm by
    :math:`1 / (2 \\lambda)` near a singularity). ``damping=0`` is the
    Moore-Penrose inverse of a full-row-rank ``J``.
    """
    jac = np.asarray(jac, dtype=np.float64)
    if jac.ndim != 2:
        raise ValueError(f"jac must be a 2-D matrix; found shape {jac.shape}")
    if not np.isfinite(damping) or damping < 0:
        raise ValueError(f"damping must be a finite number >= 0; found {damping!r}")
    gram = jac @ jac.T
    gram[np.diag_indices_from(gram)] += damping * damping
    return np.linalg.solve(gram, jac).T


def dynamically_consistent_pinv(
    jac: ArrayLike, mass: ArrayLike, inertia: ArrayLike | None = None
) -> NDArray[np.float64]:
    """Dynamically consistent generalized inverse (Khatib 1987).

    .. math:: \\bar J = M^{-1} J^T \\Lambda, \\qquad \\Lambda = (J M^{-1} J^T)^{-1}

    The nullspace projector of torques is :math:`N^T = I - J^T \\bar J^T`:
    a torque :math:`N^T \\tau_0` produces no acceleration of the task.
    """
    jac = np.asarray(jac, dtype=np.float64)
    minv_jt = np.linalg.solve(np.asarray(mass, dtype=np.float64), jac.T)
    lam = np.linalg.inv(jac @ minv_jt) if inertia is None else np.asarray(inertia, float)
    return minv_jt @ lam


# ---------------------------------------------------------------------------
# A model with its data, evaluated at a given configuration
# ---------------------------------------------------------------------------


class PandaModel:
    """A compiled arm with its data: the quantities above at a configuration ``q``.

    Parameters
    ----------
    model_xml : path-like, optional
        MJCF file of the arm (see :func:`load_model`); the package's Panda by default.
    tip_site : str
        Name of the tool tip site.
    model : mujoco.MjModel, optional
        An already compiled model (a scene that contains the arm), instead of
        ``model_xml``.

    Attributes
    ----------
    model, data : mujoco.MjModel, mujoco.MjData
    site : int
        Index of the tip site.
    q_home : ndarray, shape (7,)
        The ``home`` keyframe's joint angles (the model's ``qpos0`` if it has none).
    q_min, q_max : ndarray, shape (7,)
        Joint limits (rad).
    torque_limit : ndarray, shape (7,)
        Largest torque of each motor (N m).

    Examples
    --------
    >>> from spd_envs.robot.kinematics import PandaModel
    >>> arm = PandaModel()
    >>> arm.jacobian(arm.q_home).shape
    (6, 7)
    """

    def __init__(
        self,
        model_xml: str | os.PathLike[str] | None = None,
        tip_site: str = TIP_SITE,
        *,
        model: mujoco.MjModel | None = None,
    ) -> None:
        if model is None:
            self.path = str(default_model_path() if model_xml is None else model_xml)
            model = load_model(model_xml)
        else:
            self.path = "<compiled model>"
            check_arm(model, self.path)
        self.model = model
        self.data = mujoco.MjData(model)
        self.n = N_JOINTS
        self.site = site_id(model, tip_site, path=self.path)
        self.tip_site = tip_site
        key = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_KEY, "home")
        qpos = model.key_qpos[key] if key >= 0 else model.qpos0
        self.q_home = np.array(qpos[:N_JOINTS], dtype=np.float64)
        joints = [int(model.dof_jntid[i]) for i in range(N_JOINTS)]
        limited = model.jnt_limited[joints].astype(bool)
        ranges = model.jnt_range[joints]
        self.q_min = np.where(limited, ranges[:, 0], -np.inf)
        self.q_max = np.where(limited, ranges[:, 1], np.inf)
        ctrl = model.actuator_ctrlrange[:N_JOINTS]
        self.torque_limit = np.where(
            model.actuator_ctrllimited[:N_JOINTS].astype(bool),
            np.minimum(np.abs(ctrl[:, 0]), np.abs(ctrl[:, 1])),
            np.inf,
        )

    def forward(self, q: ArrayLike, qd: ArrayLike | None = None) -> mujoco.MjData:
        """Set the arm's state and compute the position and velocity stages."""
        q = self._joint_vector(q, "q")
        self.data.qpos[:N_JOINTS] = q
        self.data.qvel[:] = 0.0
        if qd is not None:
            self.data.qvel[:N_JOINTS] = self._joint_vector(qd, "qd")
        mujoco.mj_fwdPosition(self.model, self.data)
        mujoco.mj_fwdVelocity(self.model, self.data)
        return self.data

    def _joint_vector(self, value: Any, name: str) -> NDArray[np.float64]:
        arr = np.asarray(value, dtype=np.float64)
        if arr.shape != (N_JOINTS,) or not np.all(np.isfinite(arr)):
            raise ValueError(f"{name} must be a finite ({N_JOINTS},) array; found {value!r}")
        return arr

    def tip_kinematics(self, q: ArrayLike) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Tip position and 6 x 7 geometric Jacobian at ``q``, positions stage only.

        ``mj_kinematics`` and ``mj_comPos``, what ``mj_jacSite`` needs, without the
        mass matrix and velocity stages of :meth:`forward`: the evaluation a
        kinematic control loop pays for at every step. ``q`` is checked for its
        shape only.
        """
        if np.shape(q) != (N_JOINTS,):
            raise ValueError(f"q must be a ({N_JOINTS},) array; found shape {np.shape(q)}")
        self.data.qpos[:N_JOINTS] = q
        mujoco.mj_kinematics(self.model, self.data)
        mujoco.mj_comPos(self.model, self.data)
        jac = np.empty((6, self.model.nv))
        mujoco.mj_jacSite(self.model, self.data, jac[:3], jac[3:], self.site)
        return self.data.site_xpos[self.site].copy(), jac[:, :N_JOINTS]

    def tip_position(self, q: ArrayLike) -> NDArray[np.float64]:
        """Tip position :math:`x(q)` (m)."""
        self.forward(q)
        return tip_position(self.model, self.data, self.site)

    def tip_rotation(self, q: ArrayLike) -> NDArray[np.float64]:
        """Tip orientation :math:`R(q)`."""
        self.forward(q)
        return tip_rotation(self.model, self.data, self.site)

    def jacobian(self, q: ArrayLike) -> NDArray[np.float64]:
        """6 x 7 geometric Jacobian at ``q`` (the arm's columns)."""
        self.forward(q)
        return jacobian(self.model, self.data, self.site)[:, :N_JOINTS]

    def position_jacobian(self, q: ArrayLike) -> NDArray[np.float64]:
        """3 x 7 translational Jacobian at ``q``."""
        self.forward(q)
        return position_jacobian(self.model, self.data, self.site)[:, :N_JOINTS]

    def mass_matrix(self, q: ArrayLike) -> NDArray[np.float64]:
        """7 x 7 joint-space mass matrix at ``q``."""
        self.forward(q)
        return mass_matrix(self.model, self.data)[:N_JOINTS, :N_JOINTS]

    def bias_forces(self, q: ArrayLike, qd: ArrayLike | None = None) -> NDArray[np.float64]:
        """Gravity (and, with ``qd``, Coriolis) torques at ``(q, qd)``."""
        self.forward(q, qd)
        return bias_forces(self.model, self.data)[:N_JOINTS]

    def cartesian_inertia(
        self, q: ArrayLike, *, translational: bool = False, damping: float = 0.0
    ) -> NDArray[np.float64]:
        """:math:`\\Lambda(q)`, 6 x 6 (3 x 3 if ``translational``); :func:`cartesian_inertia`."""
        self.forward(q)
        return cartesian_inertia(
            self.model, self.data, self.site, translational=translational, damping=damping
        )


# ---------------------------------------------------------------------------
# Many configurations at once
# ---------------------------------------------------------------------------


def _quat_matrix(quat: NDArray[np.float64]) -> NDArray[np.float64]:
    w, x, y, z = quat / np.linalg.norm(quat)
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
        [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
        [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
    ])


class BatchKinematics:
    """Tip position and geometric Jacobian of a serial hinge chain at many configurations.

    The chain from the world to the body of ``site`` is read once from the compiled
    model (each body's offset and orientation in its parent, its hinge's axis and
    anchor), and evaluated for a batch of configurations in array operations:

    .. math:: T_b = T_{parent(b)}\\, \\mathrm{Trans}(p_b) \\mathrm{Rot}(R_b)
              \\mathrm{Rot}_{a_b}(q_b), \\qquad
              J_{:,i} = \\begin{pmatrix} \\omega_i \\times (x - o_i) \\\\ \\omega_i \\end{pmatrix}

    with :math:`\\omega_i` the world axis of hinge i and :math:`o_i` its world anchor:
    the quantities of :func:`tip_position` and :func:`jacobian` (equal to
    ``mj_jacSite`` to rounding), without a MuJoCo call per configuration. For
    generating data sets and batched inverse kinematics; a control loop uses
    :class:`PandaModel`.

    Parameters
    ----------
    model : mujoco.MjModel
    site : int
        Index of the tip site.

    Raises
    ------
    ValueError
        If a body of the chain has a joint that is not a hinge, or more than one.
    """

    def __init__(self, model: mujoco.MjModel, site: int) -> None:
        chain = []
        body = int(model.site_bodyid[site])
        while body != 0:
            chain.append(body)
            body = int(model.body_parentid[body])
        self._links = []
        for body in reversed(chain):
            joints = [j for j in range(model.njnt) if model.jnt_bodyid[j] == body]
            if len(joints) > 1 or any(model.jnt_type[j] != mujoco.mjtJoint.mjJNT_HINGE
                                      for j in joints):
                raise ValueError(
                    f"BatchKinematics needs a chain of bodies with one hinge joint or none; "
                    f"body {mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_BODY, body)!r} has "
                    f"joints {joints}"
                )
            hinge = None
            if joints:
                j = joints[0]
                axis = np.array(model.jnt_axis[j], dtype=np.float64)
                axis /= np.linalg.norm(axis)
                cross = np.array([[0.0, -axis[2], axis[1]], [axis[2], 0.0, -axis[0]],
                                  [-axis[1], axis[0], 0.0]])
                hinge = (int(model.jnt_qposadr[j]), axis, np.array(model.jnt_pos[j]),
                         cross, cross @ cross)
            self._links.append((np.array(model.body_pos[body], dtype=np.float64),
                                _quat_matrix(np.array(model.body_quat[body])), hinge))
        self._site_pos = np.array(model.site_pos[site], dtype=np.float64)
        self.n = sum(hinge is not None for _, _, hinge in self._links)

    def __call__(self, q: ArrayLike) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Tips ``(B, 3)`` and Jacobians ``(B, 6, n)`` at configurations ``q`` ``(B, nq)``."""
        q = np.asarray(q, dtype=np.float64)
        if q.ndim != 2 or not np.all(np.isfinite(q)):
            raise ValueError(f"q must be a finite (B, nq) array of configurations; found "
                             f"shape {q.shape}")
        rot = np.broadcast_to(np.eye(3), (q.shape[0], 3, 3))
        pos = np.zeros((q.shape[0], 3))
        axes, anchors = [], []
        for offset, orientation, hinge in self._links:
            pos = pos + rot @ offset
            rot = rot @ orientation
            if hinge is None:
                continue
            adr, axis, anchor, cross, cross2 = hinge
            angle = q[:, adr, None, None]
            turn = np.eye(3) + np.sin(angle) * cross + (1.0 - np.cos(angle)) * cross2
            world_anchor = pos + rot @ anchor
            axes.append(rot @ axis)
            anchors.append(world_anchor)
            rot = rot @ turn
            pos = world_anchor - rot @ anchor
        tip = pos + rot @ self._site_pos
        w = np.stack(axes, axis=-1)
        v = np.cross(w, tip[:, :, None] - np.stack(anchors, axis=-1), axis=1)
        return tip, np.concatenate([v, w], axis=1)
