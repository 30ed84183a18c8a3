"""Slide the Panda's tool tip up a tilted surface while pressing on it."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numpy.typing import NDArray

from spd_envs.robot._task_env import PandaTaskEnv, _range, min_jerk
from spd_envs.robot.kinematics import mujoco

__all__ = ["PandaSurfaceSlideEnv", "surface_frame"]

#: Slide length along the incline (m) and the pressing force aimed at (N).
SLIDE_LENGTH = 0.10
PRESS_FORCE = 10.0
#: Success: filtered normal force band (N), fraction of the slide in it, tangential RMSE (m).
FORCE_BAND = (3.0, 20.0)
IN_BAND_FRACTION = 0.95
MAX_TANGENTIAL_RMSE = 0.005
#: Phases (s): press into the surface, settle, slide, hold.
PRESS_END, SLIDE_START, SLIDE_END = 0.5, 0.75, 2.75
TOOL_RADIUS = 0.01
#: Middle of the slide on the nominal surface (m, world frame).
SURFACE_CENTRE = (0.55, 0.0, 0.30)


def surface_frame(angle: float) -> NDArray[np.float64]:
    """Columns: the uphill tangent ``t``, the level tangent ``b`` and the normal ``n``
    of a surface rising along +x by ``angle`` (rad)."""
    c, s = math.cos(angle), math.sin(angle)
    return np.array([[c, 0.0, -s], [0.0, 1.0, 0.0], [s, 0.0, c]])


class PandaSurfaceSlideEnv(PandaTaskEnv):
    """
    ## Description

    A Franka Panda (7 joints, torque-controlled at 1 kHz by
    `spd_envs.robot.impedance.CartesianImpedance`) presses a spherical tool tip
    (radius 1 cm) on a flat surface tilted by `angle` about the y axis and slides
    it 10 cm up the incline. The surface's position along its normal is uncertain:
    it is shifted by `offset` (drawn per episode, +-1 cm by default) from the
    nominal surface on which the reference path is planned. The reference runs
    `press_depth` (1/30 m: 10 N through a normal stiffness of 300 N/m) below the
    nominal surface, so the normal force the arm applies is the normal stiffness
    times the penetration of the reference into the *actual* surface: a stiff
    normal makes the force follow the unknown offset, a soft tangential stiffness
    lets friction (0.3) drag the tip off the path. The action is the
    translational stiffness `K` of the impedance controller; the orientation is
    held (50 N m/rad) with the tool pointing down.

    Phases: 0-0.5 s the reference moves from 2 cm above the nominal surface into
    it (minimum jerk), 0.5-0.75 s it rests, 0.75-2.75 s it slides 10 cm uphill
    (minimum jerk), 2.75-3 s it rests.

    ## Action Space

    `SPDSpace(3, min_stiffness, max_stiffness)` (50 and 3000 N/m by default), held
    over one policy step of `policy_dt` (40 ms: 40 control steps). A non-SPD, NaN,
    complex or out-of-bounds action raises a `ValueError` and nothing is stepped.
    The package's wrappers (`SpectralAction`, `TangentAction`, `ProjectAction`,
    `EnergyTank`) apply unchanged.

    ## Observation Space

    A float64 `Box` of shape `(30,)`:

    | Num   | Observation                                               |
    |-------|-----------------------------------------------------------|
    | 0-6   | joint angles q (rad)                                      |
    | 7-13  | joint velocities (rad/s)                                  |
    | 14-16 | tip position x (m, world)                                 |
    | 17-19 | tip velocity (m/s)                                        |
    | 20-22 | reference minus tip, x_d - x (m)                          |
    | 23-28 | contact wrench on the tool averaged over 25 ms (N, N m about the tip) |
    | 29    | phase: policy step / horizon, in [0, 1]                   |

    ## Rewards

    Per policy step, the mean over its control steps of

        r = -( |e_t|^2 / (5 mm)^2 + [t >= 0.5 s] ((f_n - 10 N) / 10 N)^2 )

    with `e_t` the tangential tracking error (the tip's error projected on the
    surface plane) and `f_n` the filtered normal force.

    ## Task metrics (fixed before any tuning)

    Measured over the slide (0.75-2.75 s) on the normal force averaged over 25 ms
    (as a force/torque sensor's filter would: judged on the raw force, stick-slip
    makes every stiffness chatter to 0 N):

    - `success`: filtered normal force in [3, 20] N for at least 95 % of the slide
      **and** tangential RMSE at most 5 mm;
    - continuous: `in_band_fraction`, `tangential_rmse` (m), `mean_normal_force`,
      `peak_normal_force` (N, filtered), `energy_injected` (J, the sum of the
      positive energies of the stiffness switches,
      `1/2 e^T (K_new - K_old) e`, `e = x - x_d`), `torque_saturated_steps`.

    They are in `info` at the episode's end (and from `episode_metrics()`);
    every step's `info` has `time`, `normal_force`, `tangential_error`,
    `energy_injected` (this switch's), `damper_dissipation` (J dissipated by the
    Cartesian damper over the step, for `EnergyTank`), `fault`.

    ## Starting State

    At rest, the tip 2 cm above the nominal surface at the start of the slide, the
    tool pointing down (inverse kinematics from the home pose). `reset(seed=...)`
    draws `angle` and `offset` from their ranges; `options={"angle": rad, "offset": m}`
    fixes them for one episode.

    ## Episode End

    Truncated after 3 s (75 policy steps at 25 Hz). Terminated, with
    `info["fault"]` saying why, if the simulation goes unstable (MuJoCo's bad
    qpos/qvel/qacc warnings or non-finite accelerations); the observation is then
    the last finite one, never NaN.

    ## Arguments

    - `angle=math.radians(45)`: surface angle, a number or a `(low, high)` range (rad).
    - `offset=(-0.01, 0.01)`: surface shift along its normal (m), number or range.
    - `friction=0.3`: sliding friction coefficient.
    - `press_depth=1/30`: reference depth below the nominal surface (m).
    - `min_stiffness=50`, `max_stiffness=3000` (N/m), `policy_dt=0.04` (s),
      `rotational_stiffness=50` (N m/rad), `damping_ratio=1`.
    - `model_xml=None`, `tip_site="tip"`: a user's own arm model (see docs/robot.md).
    - `control_loop=None`: `"auto"` (the default, or the environment variable
      `SPD_ENVS_CONTROL_LOOP`) runs the control steps compiled
      (`spd_envs.robot.compiled_loop`) where a C compiler builds them, else in
      Python (`env.control_loop_fallback` says why); `"python"`; `"c"` (an error
      naming the reason where it cannot build). Both give the same trajectory.
    - `render_mode=None` or `"rgb_array"` (MuJoCo's renderer; needs
      `MUJOCO_GL=egl` or `osmesa`); `path_figure()` draws the tip path with the
      stiffness ellipsoids with matplotlib only.

    ```python
    >>> import gymnasium as gym
    >>> import numpy as np
    >>> import spd_envs
    >>> env = gym.make("spd_envs/PandaSurfaceSlide-v0")
    >>> obs, info = env.reset(seed=0)
    >>> obs.shape
    (30,)
    >>> obs, reward, terminated, truncated, info = env.step(1000.0 * np.eye(3))

    ```

    ## Version History

    * v0: Initial version.
    """

    duration = 3.0
    _tool_geoms = ("tool_tip",)
    _option_keys = ("angle", "offset")

    def __init__(
        self,
        angle: float | tuple[float, float] = math.radians(45.0),
        offset: float | tuple[float, float] = (-0.01, 0.01),
        friction: float = 0.3,
        press_depth: float = 1.0 / 30.0,
        **kwargs: Any,
    ) -> None:
        self.angle_range = _range(angle, "angle", "rad")
        self.offset_range = _range(offset, "offset", "m")
        if not all(-math.radians(75) <= a <= math.radians(75) for a in self.angle_range):
            raise ValueError(f"angle must lie in [-75, 75] degrees; found {angle!r}")
        if not math.isfinite(friction) or friction < 0:
            raise ValueError(f"friction must be a finite number >= 0; found {friction!r}")
        if not math.isfinite(press_depth) or not 0 <= press_depth < 0.1:
            raise ValueError(f"press_depth must be in [0, 0.1) m; found {press_depth!r}")
        self.friction = float(friction)
        self.press_depth = float(press_depth)
        super().__init__(**kwargs)
        t = self.control_times
        self._sliding = (SLIDE_START < t) & (t <= SLIDE_END)
        self._pressing = t >= PRESS_END
        self._surface = mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_GEOM, "surface")
        self.model.geom_friction[self._surface, 0] = self.friction
        self.model.geom_friction[list(self._tool), 0] = self.friction

    def _add_task(self, spec: mujoco.MjSpec) -> None:
        self._tip_body.add_geom(
            name="tool_tip", type=mujoco.mjtGeom.mjGEOM_SPHERE, size=[TOOL_RADIUS, 0, 0],
            pos=self._tool_frame([0.0, 0.0, 0.0]), rgba=[0.9, 0.4, 0.1, 1.0],
            contype=1, conaffinity=1, solref=[0.004, 1.0],
        )
        self._task_body.add_geom(
            name="surface", type=mujoco.mjtGeom.mjGEOM_BOX, size=[0.12, 0.08, 0.01],
            pos=[0.0, 0.0, -0.01],
            rgba=[0.4, 0.55, 0.75, 1.0], contype=1, conaffinity=1, solref=[0.004, 1.0],
        )

    def _new_episode(self, options: dict[str, Any]) -> tuple[NDArray, NDArray]:
        rng = self.np_random
        angle = float(options.get("angle", rng.uniform(*self.angle_range)))
        offset = float(options.get("offset", rng.uniform(*self.offset_range)))
        for name, value in (("angle", angle), ("offset", offset)):
            if not math.isfinite(value):
                raise ValueError(f"options[{name!r}] must be a finite number; found {value!r}")
        frame = surface_frame(angle)
        t, n = frame[:, 0], frame[:, 2]
        centre = np.array(SURFACE_CENTRE)
        quat = np.empty(4)
        mujoco.mju_mat2Quat(quat, frame.reshape(9))
        self.task_position = centre + offset * n
        self.task_quaternion = quat
        self.conditions = {"angle": angle, "offset": offset, "friction": self.friction}
        self.normal, self.tangent = n, t

        times = self.dt * np.arange(1, self.n_control + 1)
        start = centre - 0.5 * SLIDE_LENGTH * t + (TOOL_RADIUS + 0.02) * n
        pressed = centre - 0.5 * SLIDE_LENGTH * t + (TOOL_RADIUS - self.press_depth) * n
        s1, ds1 = min_jerk(times / PRESS_END)
        s2, ds2 = min_jerk((times - SLIDE_START) / (SLIDE_END - SLIDE_START))
        self.reference_position = (
            start + s1[:, None] * (pressed - start) + s2[:, None] * (SLIDE_LENGTH * t)
        )
        self.reference_velocity = (
            (ds1 / PRESS_END)[:, None] * (pressed - start)
            + (ds2 / (SLIDE_END - SLIDE_START))[:, None] * (SLIDE_LENGTH * t)
        )
        home = np.empty(9)
        data = mujoco.MjData(self.model)
        data.qpos[:7] = self.q_home
        mujoco.mj_kinematics(self.model, data)
        home[:] = data.site_xmat[self.site]
        return start, home.reshape(3, 3)

    def _reset_metrics(self) -> None:
        self._slide_steps = 0
        self._in_band = 0
        self._tan2 = 0.0
        self._force_sum = 0.0
        self._force_peak = 0.0
        self._normal_force = 0.0
        self._tan_error = 0.0

    def _metrics(
        self, k0: int, error: NDArray[np.float64], tip: NDArray[np.float64],
        filtered: NDArray[np.float64],
    ) -> float:
        n = self.normal
        along = error @ n
        tan2 = np.maximum(np.einsum("ij,ij->i", error, error) - along * along, 0.0)
        f_n = filtered[:, :3] @ n
        self._normal_force, self._tan_error = float(f_n[-1]), math.sqrt(tan2[-1])
        k1 = k0 + len(error)
        slide = self._sliding[k0:k1]
        if slide.any():
            force = f_n[slide]
            self._slide_steps += np.count_nonzero(slide)
            self._in_band += np.count_nonzero((FORCE_BAND[0] <= force) & (force <= FORCE_BAND[1]))
            self._tan2 += float(tan2[slide].sum())
            self._force_sum += float(force.sum())
            self._force_peak = max(self._force_peak, float(force.max()))
        cost = tan2 / MAX_TANGENTIAL_RMSE**2
        pressing = self._pressing[k0:k1]
        if pressing.any():
            cost[pressing] += ((f_n[pressing] - PRESS_FORCE) / PRESS_FORCE) ** 2
        return -float(cost.sum())

    def _step_info(self) -> dict[str, Any]:
        return {"normal_force": self._normal_force, "tangential_error": self._tan_error}

    def episode_metrics(self) -> dict[str, Any]:
        """The task metrics of the episode so far (see the env card)."""
        n = max(self._slide_steps, 1)
        fraction = self._in_band / n
        rmse = math.sqrt(self._tan2 / n)
        complete = self._slide_steps > 0 and self.fault is None
        return {
            "success": bool(
                complete and self._k >= self.n_control
                and fraction >= IN_BAND_FRACTION and rmse <= MAX_TANGENTIAL_RMSE
            ),
            "in_band_fraction": fraction,
            "tangential_rmse": rmse,
            "mean_normal_force": self._force_sum / n,
            "peak_normal_force": self._force_peak,
            "energy_injected": self._energy_positive,
            "torque_saturated_steps": self._saturated,
            "fault": self.fault,
        }

    def _plot_axes(self) -> tuple[NDArray, NDArray, tuple[str, str]]:
        return np.array([1.0, 0, 0]), np.array([0, 0, 1.0]), ("x (m)", "z (m)")

    def _plot_task(self, ax: Any, basis: NDArray) -> None:
        centre = self.task_position
        ends = centre + np.outer([-0.09, 0.09], self.tangent)
        line = ends @ basis.T
        ax.plot(line[:, 0], line[:, 1], color="tab:blue", lw=3, alpha=0.6, label="surface")
