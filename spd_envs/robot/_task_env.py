"""What the Panda contact environments share: the scene, the 1 kHz control loop
under a stiffness action held over each policy step (in Python, or compiled by
:mod:`spd_envs.robot.compiled_loop`), the filtered contact wrench, faults, the
energy of stiffness switches, rendering and the path figure."""

from __future__ import annotations

import ctypes
import math
import os
from collections.abc import Mapping
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from numpy.typing import ArrayLike, NDArray

from spd_envs import native
from spd_envs.robot import compiled_loop
from spd_envs.robot.impedance import CartesianImpedance, rotation_error
from spd_envs.robot.kinematics import (
    N_JOINTS,
    TIP_SITE,
    default_model_path,
    load_model,
    mujoco,
    site_id,
)
from spd_envs.spaces import SPDSpace

#: Stiffness eigenvalue bounds of the action (N/m).
DEFAULT_MIN_STIFFNESS = 50.0
DEFAULT_MAX_STIFFNESS = 3000.0
#: Policy period (s): 25 Hz, 40 control steps of 1 ms.
DEFAULT_POLICY_DT = 0.04
#: Window of the force filter (s), a force/torque sensor's averaging.
FILTER_WINDOW = 0.025
#: Control steps between updates of Lambda(q), D(q) and N(q) in the controller.
MODEL_UPDATE_EVERY = 10
_UNBOUNDED = float(np.finfo(np.float32).max)
#: Contact sensors of the tool: name prefix, MuJoCo's "netforce" reduction, and the
#: width of each (force 3, torque 3 about the point, point 3).
_WRENCH_SENSOR = "spd_envs_tool_wrench_"
_REDUCE_NETFORCE = 3
_SENSOR_DIM = 9
_BAD_WARNINGS = (
    int(mujoco.mjtWarning.mjWARN_BADQACC),
    int(mujoco.mjtWarning.mjWARN_BADQVEL),
    int(mujoco.mjtWarning.mjWARN_BADQPOS),
)


def min_jerk(tau: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Minimum-jerk profile :math:`s = 10\\tau^3 - 15\\tau^4 + 6\\tau^5` and :math:`ds/d\\tau`."""
    tau = np.clip(tau, 0.0, 1.0)
    return (
        tau**3 * (10.0 - 15.0 * tau + 6.0 * tau**2),
        30.0 * tau**2 * (1.0 - tau) ** 2,
    )


def rotation_between(a: ArrayLike, b: ArrayLike) -> NDArray[np.float64]:
    """The rotation about :math:`a \\times b` that takes unit vector ``a`` to ``b``."""
    a = np.asarray(a, float) / np.linalg.norm(a)
    b = np.asarray(b, float) / np.linalg.norm(b)
    axis = np.cross(a, b)
    s, c = np.linalg.norm(axis), float(a @ b)
    if s < 1e-12:
        if c > 0:
            return np.eye(3)
        perp = np.cross(a, [1.0, 0.0, 0.0] if abs(a[0]) < 0.9 else [0.0, 1.0, 0.0])
        axis, s, c = perp / np.linalg.norm(perp), 1.0, -1.0
        angle = math.pi
    else:
        axis = axis / s
        angle = math.atan2(s, c)
    k = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    return np.eye(3) + math.sin(angle) * k + (1.0 - math.cos(angle)) * (k @ k)


def _range(value: Any, name: str, unit: str) -> tuple[float, float]:
    """A ``(low, high)`` pair of finite numbers, or one number for a fixed value."""
    if np.isscalar(value) and not isinstance(value, (bool, str)):
        value = (value, value)
    try:
        low, high = (float(v) for v in value)
    except (TypeError, ValueError):
        raise ValueError(
            f"{name} must be a number or a (low, high) pair ({unit}); found {value!r}"
        ) from None
    if not (math.isfinite(low) and math.isfinite(high)) or low > high:
        raise ValueError(f"{name} must be finite with low <= high ({unit}); found {value!r}")
    return low, high


class PandaTaskEnv(gym.Env[NDArray[np.float64], NDArray[np.float64]]):
    """Base of the Panda contact tasks (see the subclasses' env cards).

    A subclass adds its objects to the scene (:meth:`_add_task`), draws the
    episode's conditions and reference path (:meth:`_new_episode`) and
    computes its metrics (:meth:`_metrics`, :meth:`episode_metrics`).
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 25}

    #: Seconds per episode (subclasses).
    duration = 3.0

    def __init__(
        self,
        *,
        model_xml: str | os.PathLike[str] | None = None,
        tip_site: str = TIP_SITE,
        min_stiffness: float = DEFAULT_MIN_STIFFNESS,
        max_stiffness: float = DEFAULT_MAX_STIFFNESS,
        policy_dt: float = DEFAULT_POLICY_DT,
        rotational_stiffness: float = 50.0,
        damping_ratio: float = 1.0,
        render_mode: str | None = None,
        width: int = 480,
        height: int = 360,
        control_loop: str | None = None,
    ) -> None:
        loop_choice = compiled_loop.resolve_control_loop(control_loop)
        self.model_path = str(default_model_path() if model_xml is None else model_xml)
        arm = load_model(model_xml)
        tip = site_id(arm, tip_site, path=self.model_path)
        spec = mujoco.MjSpec.from_file(self.model_path)
        body_name = mujoco.mj_id2name(arm, mujoco.mjtObj.mjOBJ_BODY, int(arm.site_bodyid[tip]))
        self._tip_body = spec.body(body_name)
        self._tip_pos = arm.site_pos[tip].copy()
        self._tip_quat = arm.site_quat[tip].copy()
        rot = np.empty(9)
        mujoco.mju_quat2Mat(rot, self._tip_quat)
        self._tip_rot = rot.reshape(3, 3)
        self._add_scene(spec)
        self._add_task(spec)
        self._add_wrench_sensors(spec)
        try:
            self.model = spec.compile()
        except ValueError as exc:
            raise ValueError(
                f"model_xml {self.model_path!r}: the task's scene could not be compiled: {exc}"
            ) from None
        self.data = mujoco.MjData(self.model)
        self.site = site_id(self.model, tip_site, path=self.model_path)
        self.tip_site = tip_site
        self.dt = float(self.model.opt.timestep)
        if not math.isfinite(policy_dt) or policy_dt < self.dt:
            raise ValueError(
                f"policy_dt must be a number >= the model's timestep {self.dt:g} s; "
                f"found {policy_dt!r}"
            )
        self.control_steps = int(round(policy_dt / self.dt))
        self.policy_dt = self.control_steps * self.dt
        self.horizon = int(round(self.duration / self.policy_dt))
        self.n_control = self.horizon * self.control_steps
        self._filter_n = max(1, int(round(FILTER_WINDOW / self.dt)))

        self.action_space = SPDSpace(3, min_stiffness, max_stiffness)
        self.min_stiffness = self.action_space.min_eig
        self.max_stiffness = self.action_space.max_eig
        self.controller = CartesianImpedance(
            self.model,
            self.site,
            rotational_stiffness=rotational_stiffness,
            damping_ratio=damping_ratio,
            update_every=MODEL_UPDATE_EVERY,
        )
        key = mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_KEY, "home")
        self.q_home = np.array(
            (self.model.key_qpos[key] if key >= 0 else self.model.qpos0)[:N_JOINTS]
        )
        tool = {
            g for g in range(self.model.ngeom)
            if mujoco.mj_id2name(self.model, mujoco.mjtObj.mjOBJ_GEOM, g) in self._tool_geoms
        }
        self._tool = tool
        sensor = mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_SENSOR, _WRENCH_SENSOR + "0")
        adr = int(self.model.sensor_adr[sensor]) if self._tool_geoms else 0
        self._sensor_adr = adr
        self._sensor_width = _SENSOR_DIM * len(self._tool_geoms)
        self._sensors = self.data.sensordata[adr : adr + self._sensor_width]
        ctrl_range = self.model.actuator_ctrlrange[:N_JOINTS]
        self._torque_limit = np.ascontiguousarray(np.where(
            self.model.actuator_ctrllimited[:N_JOINTS].astype(bool),
            np.minimum(-ctrl_range[:, 0], ctrl_range[:, 1]),
            np.inf,
        ), dtype=np.float64)
        self._site_velocity = np.zeros(6)
        n = self.control_steps
        self._states = np.zeros((n, self.controller.state.size))
        self._torques = np.zeros((n, N_JOINTS))
        self._sensor_log = np.zeros((n, self._sensor_width))
        self._filtered_log = np.zeros((n, 6))
        # raw wrench of every control step, after filter_n rows of zeros (the filter's start)
        self._raw = np.zeros((self._filter_n + self.n_control, 6))
        self._buffer_sum = np.zeros(6)
        counts = np.minimum(np.arange(1, self.n_control + 1), self._filter_n)
        self._inverse_counts = (1.0 / counts)[:, None]
        #: end time (s) of every control step of the episode
        self.control_times = self.dt * np.arange(1, self.n_control + 1)
        n_obs = 2 * N_JOINTS + 9 + 6 + 1
        high = np.full(n_obs, _UNBOUNDED)
        low = -high
        low[-1], high[-1] = 0.0, 1.0
        self.observation_space = spaces.Box(low=low, high=high, dtype=np.float64)

        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(
                f"render_mode must be None or one of {self.metadata['render_modes']}; "
                f"found {render_mode!r}"
            )
        self.render_mode = render_mode
        self.metadata = {**self.metadata, "render_fps": max(1, round(1.0 / self.policy_dt))}
        self._width, self._height = int(width), int(height)
        self._renderer: Any = None
        self._step = 0
        self._episode_ready = False
        self._clear_episode()
        self._select_loop(loop_choice)

    # -- scene ---------------------------------------------------------------

    #: Names of the geoms the task's contact force is measured on (subclasses).
    _tool_geoms: tuple[str, ...] = ()

    def _add_scene(self, spec: mujoco.MjSpec) -> None:
        spec.worldbody.add_light(pos=[0.0, 0.0, 2.5], dir=[0.0, 0.0, -1.0], diffuse=[0.8] * 3)
        spec.worldbody.add_geom(
            name="floor", type=mujoco.mjtGeom.mjGEOM_PLANE, size=[1.0, 1.0, 0.05],
            rgba=[0.85, 0.85, 0.82, 1.0], contype=0, conaffinity=0,
        )
        # the task's objects ride a mocap body, placed per episode
        self._task_body = spec.worldbody.add_body(name="task", mocap=True)

    def _tool_frame(self, offset: ArrayLike) -> list[float]:
        """Position in the tip body's frame of a point ``offset`` in the tip site's frame."""
        return (self._tip_pos + self._tip_rot @ np.asarray(offset, float)).tolist()

    def _add_task(self, spec: mujoco.MjSpec) -> None:  # pragma: no cover - abstract
        raise NotImplementedError

    def _add_wrench_sensors(self, spec: mujoco.MjSpec) -> None:
        """One MuJoCo contact sensor per tool geom: the net contact force, its torque
        about the contacts' force-weighted centroid and that point, computed in C
        within ``mj_step2`` (read at every control step, converted per policy step)."""
        fields = mujoco.mjtConDataField
        data = sum(1 << int(f) for f in (fields.mjCONDATA_FORCE, fields.mjCONDATA_TORQUE,
                                         fields.mjCONDATA_POS))
        for i, name in enumerate(self._tool_geoms):
            spec.add_sensor(
                name=f"{_WRENCH_SENSOR}{i}", type=mujoco.mjtSensor.mjSENS_CONTACT,
                objtype=mujoco.mjtObj.mjOBJ_GEOM, objname=name,
                intprm=[data, _REDUCE_NETFORCE, 1],
            )

    # -- Gymnasium API --------------------------------------------------------

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[NDArray[np.float64], dict[str, Any]]:
        """Draw the episode's conditions, place the arm at rest at the start."""
        super().reset(seed=seed)
        if options is not None and not isinstance(options, Mapping):
            raise ValueError(f"options must be None or a dict; found {type(options).__name__}")
        options = {} if options is None else dict(options)
        unknown = set(options) - set(self._option_keys)
        if unknown:
            raise ValueError(
                f"options accepts {sorted(self._option_keys)}; found unknown keys {sorted(unknown)}"
            )
        m, d = self.model, self.data
        mujoco.mj_resetData(m, d)
        start, orientation = self._new_episode(options)
        self.reference_position = np.ascontiguousarray(self.reference_position, np.float64)
        self.reference_velocity = np.ascontiguousarray(self.reference_velocity, np.float64)
        d.mocap_pos[0] = self.task_position
        d.mocap_quat[0] = self.task_quaternion
        self.orientation = orientation
        q0 = self._inverse_kinematics(start, orientation)
        d.qpos[:N_JOINTS] = q0
        mujoco.mj_forward(m, d)
        self.controller.q_null = q0.copy()
        self._clear_episode()
        self._episode_ready = True
        self._x_prev_d = self.reference_position[0]
        return self._get_obs(), {"time": 0.0, **self.conditions}

    _option_keys: tuple[str, ...] = ()

    def _clear_episode(self) -> None:
        self._step = 0
        self._k = 0
        self._stiffness = None
        self._raw.fill(0.0)  # in place: the compiled loop points at these arrays
        self._buffer_sum.fill(0.0)
        self._filtered = np.zeros(6)
        self.fault: str | None = None
        self._energy_injected = 0.0
        self._energy_positive = 0.0
        self._saturated = 0
        self._path: list[NDArray[np.float64]] = []
        self._stiffness_path: list[NDArray[np.float64]] = []
        self._force_path: list[float] = []
        self._reset_metrics()

    def _inverse_kinematics(
        self, position: NDArray[np.float64], orientation: NDArray[np.float64]
    ) -> NDArray[np.float64]:
        """Joint angles placing the tip at ``position`` with ``orientation``.

        Damped least squares from the home pose (damping 1e-2, 200 iterations
        at most), the nullspace pulled towards home while the error exceeds 1 mm;
        refuses a pose it cannot reach.
        """
        m = self.model
        d = mujoco.MjData(m)
        q = self.q_home.copy()
        jac = np.empty((6, m.nv))
        lo = m.jnt_range[:N_JOINTS, 0]
        hi = m.jnt_range[:N_JOINTS, 1]
        for _ in range(200):
            d.qpos[:N_JOINTS] = q
            mujoco.mj_kinematics(m, d)
            mujoco.mj_comPos(m, d)
            err = np.empty(6)
            err[:3] = position - d.site_xpos[self.site]
            err[3:] = rotation_error(orientation, d.site_xmat[self.site].reshape(3, 3))
            if np.linalg.norm(err) < 1e-9:
                break
            mujoco.mj_jacSite(m, d, jac[:3], jac[3:], self.site)
            j = jac[:, :N_JOINTS]
            pinv = j.T @ np.linalg.inv(j @ j.T + 1e-4 * np.eye(6))
            step = pinv @ err
            if np.linalg.norm(err) > 1e-3:
                # the damped inverse's projector leaks: pull to home only while far
                step += (np.eye(N_JOINTS) - pinv @ j) @ (0.1 * (self.q_home - q))
            q = np.clip(q + step, lo, hi)
        if np.linalg.norm(err) > 1e-5:
            raise ValueError(
                f"the task's start pose {position.round(4).tolist()} is out of the arm's "
                f"reach (inverse kinematics left an error of {np.linalg.norm(err):.3g})"
            )
        return q

    def step(
        self, action: ArrayLike
    ) -> tuple[NDArray[np.float64], float, bool, bool, dict[str, Any]]:
        """Hold the stiffness ``action`` for one policy period of 1 ms control steps."""
        if not self._episode_ready:
            raise RuntimeError("call reset() before step()")
        if self._step >= self.horizon or self.fault is not None:
            raise RuntimeError(
                "the episode has ended (time limit or fault); call reset()"
            )
        self.action_space.eig_lists(action)  # refuses what is not an action, with the reason
        action = np.asarray(action, dtype=np.float64)
        stiffness = 0.5 * action + 0.5 * action.T
        d = self.data
        k0 = self._k
        e = d.site_xpos[self.site] - self.reference_position[k0]
        energy = 0.0
        if self._stiffness is not None:
            energy = 0.5 * float(e @ (stiffness - self._stiffness) @ e)
        self._energy_injected += energy
        self._energy_positive += max(energy, 0.0)
        self._stiffness = stiffness
        self.controller._hold(stiffness)
        if self._loop is None:
            done, dissipated, unstable = self._control_loop(k0)
        else:
            done, dissipated, unstable = self._compiled_control_loop(k0)
        self._k = k0 + done
        reward = self._record(k0, done) if done else 0.0
        if self.fault is None and unstable:
            self.fault = "simulation unstable (MuJoCo reset the state: bad qpos/qvel/qacc)"
        self._step += 1
        terminated = self.fault is not None
        truncated = not terminated and self._step >= self.horizon
        self._path.append(d.site_xpos[self.site].copy())
        self._stiffness_path.append(stiffness)
        obs = self._last_obs if terminated else self._get_obs()
        info = {
            "time": self._k * self.dt,
            "energy_injected": energy,
            "damper_dissipation": dissipated,
            "torque_saturated_steps": self._saturated,
            "fault": self.fault,
            **self._step_info(),
        }
        if terminated or truncated:
            info.update(self.episode_metrics())
        self._last_obs = obs
        return obs, reward / self.control_steps, terminated, truncated, info

    # -- the control loop ----------------------------------------------------------

    def _select_loop(self, choice: str) -> None:
        """Load the compiled loop for ``choice`` (``auto``, ``python`` or ``c``)."""
        #: why ``auto`` fell back to the Python loop (None: it did not)
        self.control_loop_fallback: str | None
        lib, self.control_loop_fallback = native.select(
            choice, compiled_loop.load, argument="control_loop",
            warn=compiled_loop.warn_fallback, error=compiled_loop.CompiledLoopUnavailable,
        )
        self._loop: Any = None if lib is None else self._loop_context(lib)
        #: the control loop in use: ``"c"`` (compiled) or ``"python"``
        self.control_loop = "python" if self._loop is None else "c"

    def _loop_context(self, lib: ctypes.CDLL) -> tuple[Any, ...]:
        """The compiled loop's context: sizes and pointers to arrays that never move."""
        ctrl = self.controller
        ctx = compiled_loop.LoopContext()
        ctx.m, ctx.d = self.model._address, self.data._address
        ctx.nv, ctx.narm, ctx.nz = self.model.nv, N_JOINTS, ctrl.state.size
        ctx.site, ctx.body = self.site, ctrl._body
        ctx.sensor_adr, ctx.sensor_width = self._sensor_adr, self._sensor_width
        ctx.filter_n, ctx.dt = self._filter_n, self.dt
        arrays = {
            "gains": ctrl._gains_t, "state": ctrl.state, "q_des": ctrl._q_des,
            "q_null": ctrl._q_null, "tau": ctrl._tau, "jac": ctrl._jac,
            "damping": ctrl._damping, "torque_limit": self._torque_limit,
            "states": self._states, "torques": self._torques, "sensor_log": self._sensor_log,
            "filtered": self._filtered_log, "raw": self._raw, "buffer_sum": self._buffer_sum,
            "inverse_counts": self._inverse_counts,
            "jminv": ctrl._jminv, "inverse_inertia": ctrl._inverse_inertia,
            "ct_a": ctrl._ct_a, "t": ctrl._t, "c": ctrl._c, "ct": ctrl._ct, "k6": ctrl._k6,
            "pt": ctrl._pt, "kappa": ctrl._kappa, "modal": ctrl._modal_damping,
            "inertia": ctrl._inertia, "damping_jac": ctrl._damping_jac,
            "inertia_jac": ctrl._inertia_jac, "projected": ctrl._projected,
            "jminv_arm": np.zeros((6, N_JOINTS)), "joint_terms": ctrl._joint_terms,
        }
        for name, arr in arrays.items():
            if arr.dtype != np.float64 or not arr.flags.c_contiguous:
                raise RuntimeError(f"the compiled loop needs {name} as contiguous float64")
            setattr(ctx, name, arr.ctypes.data)
        ctx.posture = int(ctrl._posture)
        ctx.dsyevd = lib.dsyevd_address
        outputs = ctypes.c_double(0.0), ctypes.c_int(0), ctypes.c_int(0), ctypes.c_int(0)
        # the arrays stay referenced here as long as the context points at them
        return (lib.spd_policy_step, ctx, ctypes.pointer(ctx), outputs,
                [ctypes.pointer(x) for x in outputs], [None, None], arrays)

    def _control_loop(self, k0: int) -> tuple[int, float, bool]:
        """Run the control steps of one policy step from control step ``k0`` in Python.

        The reference the compiled loop (:meth:`_compiled_control_loop`) is tested
        against. Each step only calls MuJoCo and the controller and copies three small
        arrays (the controller's state, the torques, the contact sensors) into the
        policy step's logs; the rest is computed from them afterwards in array
        operations (:meth:`_record`). The damper's dissipated energy is summed per
        block of steps between the controller's model updates. Returns the number
        of control steps done, that energy (J), and whether the simulation went
        unstable (MuJoCo warned of a bad qpos/qvel/qacc, after which it resets the
        state, or the state is not finite).
        """
        m, d, ctrl = self.model, self.data, self.controller
        warnings = d.warning
        before = [warnings[i].number for i in _BAD_WARNINGS]
        step1, step2, torque = mujoco.mj_step1, mujoco.mj_step2, ctrl.torque
        ref_x, ref_v = self.reference_position, self.reference_velocity
        orientation = self.orientation
        states, torques, sensor_log = self._states, self._torques, self._sensor_log
        state, sensors = ctrl.state, self._sensors
        applied = d.ctrl[:N_JOINTS]
        n, every, dt = self.control_steps, ctrl.update_every, self.dt
        done, dissipated = 0, 0.0
        for first in range(0, n, every):
            last = min(first + every, n)
            for i in range(first, last):
                k = k0 + i
                step1(m, d)
                if d.time < (k - 0.5) * dt:
                    break  # MuJoCo found a bad state and reset the data (time to 0)
                try:
                    torque(d, ref_x[k], orientation, ref_v[k], out=applied)
                except np.linalg.LinAlgError:
                    self.fault = "controller failed: singular Cartesian inertia (singular pose)"
                    break
                states[i] = state
                torques[i] = applied
                step2(m, d)
                sensor_log[i] = sensors
                done = i + 1
            if done > first:
                dissipated += dt * float(ctrl.damper_power(states[first:done]).sum())
            if done < last:
                break
        saturated = np.abs(self._torques[:done]) > self._torque_limit
        self._saturated += int(np.count_nonzero(saturated.any(axis=1)))
        self._filter_wrench(k0, done)
        unstable = any(warnings[i].number != n for i, n in zip(_BAD_WARNINGS, before)) or not (
            np.isfinite(d.qpos).all() and np.isfinite(d.qvel).all()
        )
        return done, dissipated, unstable

    def _compiled_control_loop(self, k0: int) -> tuple[int, float, bool]:
        """:meth:`_control_loop` in one call of ``compiled_loop.c``: the control
        steps, the controller's model updates, the torque saturation, the wrench
        and its filter."""
        ctrl = self.controller
        policy_step, ctx, ctx_p, outputs, pointers, refs, _ = self._loop
        dissipated, saturated, fault, unstable = outputs
        ctx.damping_ratio = ctrl.damping_ratio
        ctx.nullspace_stiffness = ctrl.nullspace_stiffness
        ctx.nullspace_damping = ctrl.nullspace_damping
        if self.orientation is not ctrl._orientation:
            ctrl._set_orientation(self.orientation)
        if refs[0] is not self.reference_position or refs[1] is not self.reference_velocity:
            ref_x = np.ascontiguousarray(self.reference_position, np.float64)
            ref_v = np.ascontiguousarray(self.reference_velocity, np.float64)
            if ref_x.shape != (self.n_control, 3) or ref_v.shape != (self.n_control, 3):
                raise ValueError(
                    f"reference_position and reference_velocity must be ({self.n_control}, 3) "
                    f"arrays; found {ref_x.shape} and {ref_v.shape}"
                )
            refs[:] = self.reference_position, self.reference_velocity, ref_x, ref_v
            ctx.ref_x, ctx.ref_v = ref_x.ctypes.data, ref_v.ctypes.data
        dissipated.value, saturated.value = 0.0, 0
        done = policy_step(ctx_p, k0, self.control_steps, ctrl.update_every, *pointers)
        if fault.value:
            self.fault = "controller failed: singular Cartesian inertia (singular pose)"
        ctrl._count = done
        self._saturated += saturated.value
        return done, dissipated.value, bool(unstable.value)

    def _filter_wrench(self, k0: int, done: int) -> None:
        """The contact wrench about the tip of control steps ``k0 .. k0 + done`` from
        the sensors' log, and its running 25 ms average (``_filtered_log``)."""
        if not done:
            return
        k1, n_filter = k0 + done, self._filter_n
        tip = self.reference_position[k0:k1] + (-self._states[:done, :3])
        wrench = self._raw[n_filter + k0 : n_filter + k1]
        wrench[:] = 0.0
        sensors = self._sensor_log[:done]
        for j in range(0, self._sensor_width, _SENSOR_DIM):
            # the sensor reports the tool's force on the world: the tool's wrench is minus it
            f = sensors[:, j : j + 3]
            r = sensors[:, j + 6 : j + 9] - tip
            wrench[:, :3] -= f
            wrench[:, 3:] -= sensors[:, j + 3 : j + 6]
            wrench[:, 3] -= r[:, 1] * f[:, 2] - r[:, 2] * f[:, 1]
            wrench[:, 4] -= r[:, 2] * f[:, 0] - r[:, 0] * f[:, 2]
            wrench[:, 5] -= r[:, 0] * f[:, 1] - r[:, 1] * f[:, 0]
        # the running sum of the last n_filter wrenches: add the new one, subtract the oldest
        steps = np.empty((2 * done + 1, 6))
        steps[0] = self._buffer_sum
        steps[1::2] = wrench
        np.negative(self._raw[k0:k1], out=steps[2::2])
        totals = np.cumsum(steps, axis=0)[2::2]
        self._buffer_sum[:] = totals[-1]
        np.multiply(totals, self._inverse_counts[k0:k1], out=self._filtered_log[:done])

    def _record(self, k0: int, done: int) -> float:
        """The task metrics of control steps ``k0 .. k0 + done`` from the logs (the
        tip error, the tip, the filtered wrench); returns the sum of the steps' rewards."""
        error = -self._states[:done, :3]  # x - x_d, with x as the controller read it
        tip = self.reference_position[k0 : k0 + done] + error
        filtered = self._filtered_log[:done]
        self._filtered = filtered[-1].copy()
        return self._metrics(k0, error, tip, filtered)

    def _metrics(
        self, k0: int, error: NDArray[np.float64], tip: NDArray[np.float64],
        filtered: NDArray[np.float64],
    ) -> float:  # pragma: no cover - abstract
        """Add control steps ``k0, k0 + 1, ...`` to the task metrics; return the sum of
        their rewards. Rows: the tip error ``x - x_d``, the tip position ``x`` and the
        filtered contact wrench on the tool, per control step (subclasses)."""
        raise NotImplementedError

    def _get_obs(self) -> NDArray[np.float64]:
        d = self.data
        k = min(self._k, self.n_control - 1)
        x = d.site_xpos[self.site]
        vel = self._site_velocity
        mujoco.mj_objectVelocity(self.model, d, mujoco.mjtObj.mjOBJ_SITE, self.site, vel, 0)
        obs = np.empty(self.observation_space.shape[0])
        obs[:N_JOINTS] = d.qpos[:N_JOINTS]
        obs[N_JOINTS : 2 * N_JOINTS] = d.qvel[:N_JOINTS]
        obs[14:17] = x
        obs[17:20] = vel[3:]
        mujoco.mju_sub3(obs[20:23], self.reference_position[k], x)
        obs[23:29] = self._filtered
        obs[29] = self._step / self.horizon
        self._last_obs = obs
        return obs.copy()

    # -- state ------------------------------------------------------------------

    @property
    def stiffness(self) -> NDArray[np.float64] | None:
        """Stiffness held over the last step (None before the first step)."""
        return None if self._stiffness is None else self._stiffness.copy()

    @property
    def spring_displacement(self) -> NDArray[np.float64]:
        """:math:`x - x_d` now (m): the deflection of the Cartesian spring."""
        k = min(self._k, self.n_control - 1)
        return self.data.site_xpos[self.site] - self.reference_position[k]

    @property
    def filtered_wrench(self) -> NDArray[np.float64]:
        """The contact wrench on the tool averaged over the last 25 ms (N, N m)."""
        return self._filtered.copy()

    # -- rendering --------------------------------------------------------------

    def render(self) -> NDArray[np.uint8] | None:
        """The scene through MuJoCo's renderer (needs an OpenGL backend: ``MUJOCO_GL=egl``
        or ``osmesa``)."""
        if self.render_mode is None:
            gym.logger.warn("render() called without a render_mode; pass render_mode='rgb_array'")
            return None
        if self._renderer is None:
            try:
                self._renderer = mujoco.Renderer(self.model, self._height, self._width)
            except Exception as exc:  # noqa: BLE001 - MuJoCo raises several types without GL
                raise gym.error.DependencyNotInstalled(
                    "rendering needs an OpenGL backend for MuJoCo: set MUJOCO_GL=egl (with "
                    "libEGL; on Debian apt-get install libegl1 libgl1-mesa-dri) or "
                    "MUJOCO_GL=osmesa (with libOSMesa; apt-get install libosmesa6) before "
                    "mujoco is imported; the path figure "
                    f"(path_figure()) needs only matplotlib ({type(exc).__name__}: {exc})"
                ) from exc
        camera = mujoco.MjvCamera()
        camera.lookat[:] = self.reference_position[0]
        camera.distance, camera.azimuth, camera.elevation = 1.0, 135.0, -20.0
        self._renderer.update_scene(self.data, camera)
        return self._renderer.render().copy()

    def path_figure(self, ax: Any = None, every: int = 5, scale: float | None = None) -> Any:
        """Matplotlib figure of the tip path and the stiffness ellipsoids along it.

        The path so far (black), the reference (dashed), and every ``every``-th
        policy step's stiffness ellipsoid :math:`\\{K u : \\|u\\| = 1\\}`
        projected on the task's plane (the two axes of :meth:`_plot_axes`),
        ``max_stiffness`` drawn as ``scale`` m (2 cm by default).
        """
        import matplotlib.pyplot as plt
        from matplotlib.patches import Polygon

        if ax is None:
            fig, ax = plt.subplots(figsize=(4.5, 4))
        else:
            fig = ax.figure
        u, v, labels = self._plot_axes()
        basis = np.stack([u, v])
        ref = self.reference_position[: max(self._k, 1)] @ basis.T
        ax.plot(ref[:, 0], ref[:, 1], "--", color="0.5", lw=1, label="reference")
        if self._path:
            path = np.array(self._path) @ basis.T
            ax.plot(path[:, 0], path[:, 1], color="k", lw=1.2, label="tip")
            angle = np.linspace(0, 2 * np.pi, 65)
            circle = np.stack([np.cos(angle), np.sin(angle)])
            size = (0.02 if scale is None else scale) / self.max_stiffness
            for i in range(0, len(self._path), every):
                k2 = basis @ self._stiffness_path[i] @ self._stiffness_path[i] @ basis.T
                w, vec = np.linalg.eigh(k2)
                axes = size * (vec * np.sqrt(np.maximum(w, 0))) @ circle
                ax.add_patch(Polygon((path[i][:, None] + axes).T, closed=True,
                                     fc=(0.2, 0.6, 0.3, 0.25), ec="tab:green", lw=0.6))
        self._plot_task(ax, basis)
        ax.set_aspect("equal")
        ax.set_xlabel(labels[0])
        ax.set_ylabel(labels[1])
        ax.legend(fontsize=7, loc="best")
        return fig

    def close(self) -> None:
        """Release the renderer."""
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None
