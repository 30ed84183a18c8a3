"""Insert a peg held by the Panda into a tilted, misaligned hole."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from spd_envs.robot._task_env import PandaTaskEnv, _range, min_jerk, rotation_between
from spd_envs.robot.kinematics import mujoco

__all__ = ["PandaPegInHoleEnv", "hole_frame", "insertion_path"]

#: Peg: a capsule of this radius (m) and cylinder length (m), its lower end
#: PEG_RADIUS past the tip site.
PEG_RADIUS = 0.01
PEG_LENGTH = 0.06
#: Hole depth (m); the reference takes the peg's end to REFERENCE_DEPTH.
HOLE_DEPTH = 0.04
REFERENCE_DEPTH = 0.03
#: Success: the peg's end at least this deep (m) within the episode, peak filtered
#: contact force at most this (N).
SUCCESS_DEPTH = 0.025
MAX_FORCE = 25.0
#: Phases (s): approach the entrance, insert, hold.
APPROACH_END, INSERT_END = 0.5, 2.0
#: Nominal hole entrance (m, world frame) and the azimuth of its tilt axis (rad).
HOLE_ENTRANCE = (0.55, 0.05, 0.22)
TILT_AZIMUTH = math.radians(30.0)


def hole_frame(tilt: float, azimuth: float = TILT_AZIMUTH) -> NDArray[np.float64]:
    """Columns: two lateral axes ``u``, ``v`` and the hole axis ``a`` (out of the hole),
    ``a`` tilted by ``tilt`` (rad) from vertical about the horizontal axis at ``azimuth``."""
    axis = np.array([math.cos(azimuth), math.sin(azimuth), 0.0])
    c, s = math.cos(tilt), math.sin(tilt)
    k = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    rot = np.eye(3) + s * k + (1.0 - c) * (k @ k)
    return rot


def insertion_path(
    times: NDArray[np.float64], entrance: ArrayLike, axis: ArrayLike, pace: float = 1.0
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """The insertion's reference for the tip site (the centre of the peg's rounded end).

    Minimum jerk from 3 cm above ``entrance`` along ``axis`` (out of the hole) to
    0.5 cm above it over ``[0, 0.5]`` s, then to 3 cm deep over ``[0.5, 0.5 + 1.5
    pace]`` s, held after; positions and velocities at ``times`` (s), ``(T, 3)``.
    """
    entrance = np.asarray(entrance, float)
    a = np.asarray(axis, float)
    start = entrance + (0.03 + PEG_RADIUS) * a
    above = entrance + (0.005 + PEG_RADIUS) * a
    inserted = entrance - (REFERENCE_DEPTH - PEG_RADIUS) * a
    insert = (INSERT_END - APPROACH_END) * pace
    s1, ds1 = min_jerk(times / APPROACH_END)
    s2, ds2 = min_jerk((times - APPROACH_END) / insert)
    position = start + s1[:, None] * (above - start) + s2[:, None] * (inserted - above)
    velocity = ((ds1 / APPROACH_END)[:, None] * (above - start)
                + (ds2 / insert)[:, None] * (inserted - above))
    return position, velocity


def _hole_boxes(
    half_width: float, chamfer: float, depth: float = HOLE_DEPTH, side: float = 0.03
) -> list[tuple[str, list[float], list[float], list[float]]]:
    """The hole as boxes ``(name, pos, half sizes, quat)`` in the hole's frame (z out of it).

    A square hole of half-width ``half_width`` whose four walls each have a 45 degree
    chamfer of width ``chamfer`` at the entrance; the union of three boxes per wall is
    exactly the chamfered wall (the straight part below the chamfer, the part beside
    it, and a box whose face is the chamfer, the rest of it buried in the other two).
    """
    w, c, span = half_width, chamfer, half_width + chamfer + 2 * side
    boxes = []
    for k, label in enumerate(("u+", "v+", "u-", "v-")):
        turn = np.array([[math.cos(k * math.pi / 2), -math.sin(k * math.pi / 2), 0.0],
                         [math.sin(k * math.pi / 2), math.cos(k * math.pi / 2), 0.0],
                         [0.0, 0.0, 1.0]])
        # the wall on the +x side, in the (x, z) plane, spanning y in [-span, span]
        parts = [(f"wall_{label}", [w + side, 0.0, -(depth + c) / 2],
                  [side, span, (depth - c) / 2], np.eye(3))]
        if c > 0:
            parts.append((f"wall_{label}_top", [w + side + c / 2, 0.0, -c / 2],
                          [side - c / 2, span, c / 2], np.eye(3)))
            face = np.array([1.0, 0.0, 1.0]) / math.sqrt(2.0)
            inward = np.array([1.0, 0.0, -1.0]) / math.sqrt(2.0)
            centre = np.array([w + c / 2, 0.0, -c / 2]) + (c / (2 * math.sqrt(2.0))) * inward
            axes = np.column_stack([face, [0.0, 1.0, 0.0], np.cross(face, [0.0, 1.0, 0.0])])
            parts.append((f"chamfer_{label}", centre.tolist(),
                          [c / math.sqrt(2.0), span, c / (2 * math.sqrt(2.0))], axes))
        for name, pos, size, axes in parts:
            quat = np.empty(4)
            mujoco.mju_mat2Quat(quat, (turn @ axes).reshape(9))
            boxes.append((name, (turn @ np.asarray(pos)).tolist(), list(size), quat.tolist()))
    boxes.append(("hole_bottom", [0.0, 0.0, -depth - 0.01], [span, span, 0.01], [1.0, 0, 0, 0]))
    return boxes


class PandaPegInHoleEnv(PandaTaskEnv):
    """
    ## Description

    A Franka Panda (7 joints, torque-controlled at 1 kHz by
    `spd_envs.robot.impedance.CartesianImpedance`) holds a peg (a capsule of
    radius 1 cm) and inserts it into a square hole of depth 4 cm whose axis is
    tilted by `tilt` (20 degrees by default) from vertical about a horizontal
    axis at 30 degrees azimuth: off the base axes. The hole's half-width is the
    peg radius plus `clearance` (1 mm); its entrance has a 45 degree chamfer
    `chamfer` (6 mm) wide; peg and hole have Coulomb friction `friction` (0.6,
    dry metal on metal). The hole is displaced laterally from its nominal
    position by an unknown `misalignment`, drawn per episode uniformly over the
    annulus of radii 8 to 10 mm (any direction). The reference is planned on the
    nominal hole (:func:`insertion_path`): the peg aligned with the nominal axis
    (held by the rotational stiffness, 50 N m/rad), approach 0-0.5 s from 3 cm
    above the entrance to 0.5 cm above it, insertion 0.5-2 s to a depth of 3 cm
    (minimum jerk), hold 2-3 s. The action is the translational stiffness `K`.

    Why the stiffness decides: once the chamfer has guided the peg into the
    hole, the Cartesian spring is deflected by the misalignment `e` across the
    axis and presses the peg on the wall with about `k_lat e`; friction then
    resists insertion with `mu k_lat e`, which the axial spring must beat with
    the reference's 5 mm past the required depth, `k_ax * 5 mm`. An isotropic
    `k I` falls about `mu e` short whatever `k` (5 mm or more at `e >= 9` mm),
    and a stiff one also presses hard on the chamfer (the 25 N limit); a
    stiffness compliant across the actual hole axis and stiff along it inserts.

    ## Action Space

    As `PandaSurfaceSlide-v0`: `SPDSpace(3, 50, 3000)` N/m held for 40 ms; a
    non-SPD, NaN, complex or out-of-bounds action raises a `ValueError` and
    nothing is stepped.

    ## Observation Space

    As `PandaSurfaceSlide-v0`: a float64 `Box` of shape `(30,)` (joint angles and
    velocities, tip position and velocity, `x_d - x`, the contact wrench on the
    peg averaged over 25 ms, the phase).

    ## Rewards

    Per policy step, the mean over its control steps of

        r = -( max(0, 2.5 cm - depth) / 2.5 cm + (|f| / 25 N)^2 )

    with `depth` the depth of the peg's end below the actual entrance, along the
    actual hole axis, and `|f|` the filtered contact force.

    ## Task metrics (fixed before any tuning)

    - `success`: the peg's end at least 2.5 cm deep within the 3 s episode
      **and** the peak filtered contact force at most 25 N;
    - continuous: `depth` (final, m), `max_depth` (m), `time_to_insert` (s to
      2.5 cm; NaN if never), `peak_force`, `mean_force` (N, filtered, from first
      contact), `lateral_error` (final distance of the peg's end from the actual
      axis, m), `energy_injected` (J), `torque_saturated_steps`.

    ## Starting State

    At rest, the peg's tip 3 cm above the nominal entrance along the nominal axis,
    aligned with it. `reset(seed=...)` draws `tilt` and the misalignment;
    `options={"tilt": rad, "misalignment": (du, dv)}` fixes them (m, along the hole's
    lateral axes).

    ## Episode End

    Truncated after 3 s (75 policy steps); terminated with `info["fault"]` if
    the simulation goes unstable (the observation stays the last finite one).

    ## Arguments

    - `tilt=math.radians(20)`: hole tilt (rad), a number or a `(low, high)` range.
    - `misalignment=(0.008, 0.010)`: radii (m) of the annulus the lateral offset is
      drawn from; one number `r` draws from the disc of radius `r`.
    - `clearance=0.001` (m), `friction=0.6`, `chamfer=0.006` (m; 0 for a sharp edge).
    - `min_stiffness`, `max_stiffness`, `policy_dt`, `rotational_stiffness`,
      `damping_ratio`, `model_xml`, `tip_site`, `control_loop`, `render_mode`: as
      `PandaSurfaceSlide-v0`.

    ## Version History

    * v0: Initial version.
    """

    duration = 3.0
    #: Radii (m) of the annulus the lateral misalignment is drawn from.
    DEFAULT_MISALIGNMENT = (0.008, 0.010)
    _tool_geoms = ("peg",)
    _option_keys = ("tilt", "misalignment")
    def __init__(
        self,
        tilt: float | tuple[float, float] = math.radians(20.0),
        misalignment: float | tuple[float, float] = DEFAULT_MISALIGNMENT,
        clearance: float = 0.001,
        friction: float = 0.6,
        chamfer: float = 0.006,
        **kwargs: Any,
    ) -> None:
        self.tilt_range = _range(tilt, "tilt", "rad")
        if not all(0.0 <= a <= math.radians(45) for a in self.tilt_range):
            raise ValueError(f"tilt must lie in [0, 45] degrees; found {tilt!r}")
        if np.isscalar(misalignment) and not isinstance(misalignment, bool):
            radii = (0.0, misalignment)
        else:
            radii = _range(misalignment, "misalignment", "m")
        for name, value, top in (
            ("misalignment", radii[0], 0.02), ("misalignment", radii[1], 0.02),
            ("clearance", clearance, 0.01), ("friction", friction, 5.0),
            ("chamfer", chamfer, 0.02),
        ):
            if isinstance(value, bool) or not np.isscalar(value) or not 0 <= value <= top:
                raise ValueError(
                    f"{name} must be a number (m for lengths) in [0, {top}]; found {value!r}"
                )
        self.misalignment = (float(radii[0]), float(radii[1]))
        self.clearance = float(clearance)
        self.friction = float(friction)
        self.chamfer = float(chamfer)
        super().__init__(**kwargs)
        task = mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_BODY, "task")
        for g in self._tool | set(np.flatnonzero(self.model.geom_bodyid == task).tolist()):
            self.model.geom_friction[g, 0] = self.friction

    def _add_task(self, spec: mujoco.MjSpec) -> None:
        self._tip_body.add_geom(
            name="peg", type=mujoco.mjtGeom.mjGEOM_CAPSULE, size=[PEG_RADIUS, 0, 0],
            fromto=self._tool_frame([0, 0, -PEG_LENGTH]) + self._tool_frame([0, 0, 0]),
            rgba=[0.9, 0.4, 0.1, 1.0], contype=1, conaffinity=1, solref=[0.004, 1.0],
        )
        for name, pos, size, quat in _hole_boxes(PEG_RADIUS + self.clearance, self.chamfer):
            self._task_body.add_geom(
                name=name, type=mujoco.mjtGeom.mjGEOM_BOX, pos=pos, size=size, quat=quat,
                rgba=[0.45, 0.5, 0.6, 1.0], contype=1, conaffinity=1, solref=[0.004, 1.0],
            )

    def _new_episode(self, options: dict[str, Any]) -> tuple[NDArray, NDArray]:
        rng = self.np_random
        tilt = float(options.get("tilt", rng.uniform(*self.tilt_range)))
        if "misalignment" in options:
            offset = np.asarray(options["misalignment"], dtype=float)
            if offset.shape != (2,) or not np.all(np.isfinite(offset)):
                raise ValueError(
                    "options['misalignment'] must be a finite (2,) lateral offset (m); "
                    f"found {options['misalignment']!r}"
                )
        else:
            low, high = self.misalignment
            # uniform over the annulus low <= r <= high
            radius = math.sqrt(rng.uniform(low * low, high * high))
            phi = rng.uniform(0.0, 2.0 * math.pi)
            offset = radius * np.array([math.cos(phi), math.sin(phi)])
        if not math.isfinite(tilt):
            raise ValueError(f"options['tilt'] must be a finite number; found {tilt!r}")
        frame = hole_frame(tilt)
        u, v, a = frame[:, 0], frame[:, 1], frame[:, 2]
        actual = np.array(HOLE_ENTRANCE) + offset[0] * u + offset[1] * v
        quat = np.empty(4)
        mujoco.mju_mat2Quat(quat, frame.reshape(9))
        self.task_position, self.task_quaternion = actual, quat
        self.axis, self.entrance = a, actual
        self.conditions = {
            "tilt": tilt, "misalignment": offset.tolist(), "friction": self.friction,
            "clearance": self.clearance, "chamfer": self.chamfer,
        }

        times = self.dt * np.arange(1, self.n_control + 1)
        nominal = np.array(HOLE_ENTRANCE)
        self.reference_position, self.reference_velocity = insertion_path(times, nominal, a)
        start = insertion_path(np.zeros(1), nominal, a)[0][0]
        data = mujoco.MjData(self.model)
        data.qpos[:7] = self.q_home
        mujoco.mj_kinematics(self.model, data)
        home = data.site_xmat[self.site].reshape(3, 3).copy()
        # turn the tool axis (the site's z, down at home) onto -a
        orientation = rotation_between(home[:, 2], -a) @ home
        return start, orientation

    def _reset_metrics(self) -> None:
        self._depth = -np.inf
        self._max_depth = -np.inf
        self._insert_time = math.nan
        self._force_peak = 0.0
        self._force_sum = 0.0
        self._force_n = 0
        self._touched = False
        self._force_now = 0.0

    def _metrics(
        self, k0: int, error: NDArray[np.float64], tip: NDArray[np.float64],
        filtered: NDArray[np.float64],
    ) -> float:
        depth = PEG_RADIUS - (tip - self.entrance) @ self.axis
        self._depth = float(depth[-1])
        self._max_depth = max(self._max_depth, float(depth.max()))
        if math.isnan(self._insert_time):
            inserted = np.flatnonzero(depth >= SUCCESS_DEPTH)
            if inserted.size:
                self._insert_time = (k0 + 1 + int(inserted[0])) * self.dt
        force = np.sqrt(np.einsum("ij,ij->i", filtered[:, :3], filtered[:, :3]))
        self._force_now = float(force[-1])
        touching = np.flatnonzero(force > 0.0)
        if not self._touched and touching.size:
            self._touched = True
            counted = force[int(touching[0]):]
        else:
            counted = force if self._touched else force[:0]
        self._force_sum += float(counted.sum())
        self._force_n += int(counted.size)
        self._force_peak = max(self._force_peak, float(force.max()))
        shortfall = np.maximum(0.0, SUCCESS_DEPTH - depth) / SUCCESS_DEPTH
        return -float((shortfall + (force / MAX_FORCE) ** 2).sum())

    def _step_info(self) -> dict[str, Any]:
        return {"depth": self._depth, "contact_force": self._force_now}

    def episode_metrics(self) -> dict[str, Any]:
        """The task metrics of the episode so far (see the env card)."""
        e = self.data.site_xpos[self.site] - self.entrance
        lateral = e - (e @ self.axis) * self.axis
        return {
            "success": bool(
                self.fault is None and self._max_depth >= SUCCESS_DEPTH
                and self._force_peak <= MAX_FORCE
            ),
            "depth": self._depth,
            "max_depth": self._max_depth,
            "time_to_insert": self._insert_time,
            "peak_force": self._force_peak,
            "mean_force": self._force_sum / max(self._force_n, 1),
            "lateral_error": float(np.linalg.norm(lateral)),
            "energy_injected": self._energy_positive,
            "torque_saturated_steps": self._saturated,
            "fault": self.fault,
        }

    def _plot_axes(self) -> tuple[NDArray, NDArray, tuple[str, str]]:
        frame = hole_frame(self.conditions["tilt"])
        return frame[:, 0], frame[:, 2], ("across the hole, u (m)", "along the hole axis (m)")

    def _plot_task(self, ax: Any, basis: NDArray) -> None:
        w = PEG_RADIUS + self.clearance
        frame = hole_frame(self.conditions["tilt"])
        u, a = frame[:, 0], frame[:, 2]
        for sign in (-1.0, 1.0):
            wall = self.entrance + sign * w * u + np.outer([0.0, -HOLE_DEPTH], a)
            line = wall @ basis.T
            ax.plot(line[:, 0], line[:, 1], color="tab:blue", lw=3, alpha=0.6,
                    label="hole" if sign > 0 else None)
