"""Cost of the Panda's control loop: ``python -m evaluation.bench.robot [--repeats N]``.

Side by side, alternating within each repeat, medians over repeats (needs the
``robot`` extra), on the surface slide under the task-aligned stiffness. The
control-step figures are CPU time of this process (``time.process_time``: on a
shared machine the time the process waits for a core is not counted), the
throughput is wall time (``make_vec`` async steps in subprocesses):

- per control step (1 ms of simulated time): the bare physics, ``mj_step``
  replaying the torques the environment applied (the same trajectory and
  contacts, one torque-vector copy per step); ``mj_step1`` + the impedance
  controller + ``mj_step2`` on that trajectory; the controller alone (the
  difference); and a whole policy step of the environment divided by its control
  steps (controller, contact wrench, force filter, metrics, observation);
- environment throughput: policy steps per second of one environment and of
  ``gym.make_vec`` with 8 environments, sync and async.
"""

from __future__ import annotations

import argparse
import statistics
import time
from collections.abc import Callable, Sequence

import gymnasium as gym
import numpy as np

__all__ = ["benchmark_control", "benchmark_throughput", "main"]

ENV_ID = "spd_envs/PandaSurfaceSlide-v0"


def _stiffness() -> np.ndarray:
    from spd_envs.robot.surface_slide import surface_frame

    frame = surface_frame(np.radians(45.0))
    return frame @ np.diag([2000.0, 2000.0, 300.0]) @ frame.T


def benchmark_control(
    repeats: int = 7, policy_steps: int = 25, print_fn: Callable[[str], None] = print
) -> dict[str, float]:
    """Print and return the median microseconds per control step of each loop.

    ``policy_steps`` policy steps from the start of an episode (25: 1 s, the
    press into the surface and the start of the rest on it).
    """
    import mujoco

    from spd_envs.robot.surface_slide import PandaSurfaceSlideEnv

    env = PandaSurfaceSlideEnv()
    m, d, ctrl = env.model, env.data, env.controller
    stiffness = _stiffness()
    steps = policy_steps * env.control_steps
    applied = d.ctrl[:7]

    def start() -> None:
        env.reset(seed=0, options={"offset": 0.0})

    def policy() -> float:
        start()
        t0 = time.process_time()
        for _ in range(policy_steps):
            env.step(stiffness)
        return (time.process_time() - t0) / steps

    # the torques of the environment's run: every loop below follows its trajectory
    start()
    torques = []
    for _ in range(policy_steps):
        env.step(stiffness)
        torques.append(env._torques.copy())
    rows = list(np.concatenate(torques))
    final = d.qpos.copy()

    def bare() -> float:
        start()
        t0 = time.process_time()
        for row in rows:
            applied[:] = row
            mujoco.mj_step(m, d)
        return (time.process_time() - t0) / steps

    def controlled() -> float:
        start()
        ctrl.set_stiffness(stiffness)
        ref_x, ref_v, rot = env.reference_position, env.reference_velocity, env.orientation
        t0 = time.process_time()
        for k in range(steps):
            mujoco.mj_step1(m, d)
            ctrl.torque(d, ref_x[k], rot, ref_v[k], out=applied)
            mujoco.mj_step2(m, d)
        return (time.process_time() - t0) / steps

    runs: dict[str, list[float]] = {"bare": [], "controlled": [], "policy": []}
    loops = {"bare": bare, "controlled": controlled, "policy": policy}
    for name, fn in loops.items():  # warm-up, and the three follow one trajectory
        fn()
        if not np.array_equal(d.qpos, final):
            raise RuntimeError(f"the {name} loop left the environment's trajectory")
    for _ in range(repeats):
        for name, fn in loops.items():
            runs[name].append(fn())
    med = {k: 1e6 * statistics.median(v) for k, v in runs.items()}
    controller = statistics.median(
        1e6 * (c - b) for b, c in zip(runs["bare"], runs["controlled"])
    )
    out = {
        "mj_step_us": med["bare"],
        "step1_controller_step2_us": med["controlled"],
        "controller_us": controller,
        "controller_over_mj_step": controller / med["bare"],
        "env_per_control_step_us": med["policy"],
        "policy_step_over_physics": med["policy"] / med["bare"],
    }
    print_fn(f"per control step (1 ms simulated), CPU time, median of {repeats} repeats of "
             f"{steps} steps ({policy_steps} policy steps)")
    print_fn(f"  bare mj_step (replayed torques)   {out['mj_step_us']:8.1f} us")
    print_fn(f"  mj_step1 + controller + mj_step2  {out['step1_controller_step2_us']:8.1f} us")
    print_fn(f"  controller alone                  {out['controller_us']:8.1f} us "
             f"({out['controller_over_mj_step']:.2f} x mj_step; target <= 1)")
    print_fn(f"  environment, per control step     {out['env_per_control_step_us']:8.1f} us "
             f"({out['policy_step_over_physics']:.2f} x physics; target <= 2)")
    env.close()
    return out


def benchmark_throughput(
    repeats: int = 3, policy_steps: int = 25, n_envs: int = 8,
    print_fn: Callable[[str], None] = print,
) -> dict[str, float]:
    """Print and return policy steps per second: one env, ``make_vec`` sync and async."""
    import spd_envs  # noqa: F401 - registers the ids

    stiffness = _stiffness()
    out = {}

    def rate(env: gym.Env | gym.vector.VectorEnv, action: np.ndarray, count: int) -> float:
        times = []
        for _ in range(repeats):
            env.reset(seed=0)
            t0 = time.perf_counter()
            for _ in range(policy_steps):
                env.step(action)
            times.append(time.perf_counter() - t0)
        return count * policy_steps / statistics.median(times)

    env = gym.make(ENV_ID)
    out["one_env"] = rate(env, stiffness, 1)
    env.close()
    batch = np.stack([stiffness] * n_envs)
    for mode in ("sync", "async"):
        envs = gym.make_vec(ENV_ID, num_envs=n_envs, vectorization_mode=mode)
        out[f"make_vec_{mode}"] = rate(envs, batch, n_envs)
        envs.close()
    print_fn(f"policy steps per second (40 ms of simulated time each), median of {repeats}")
    print_fn(f"  one environment          {out['one_env']:8.1f}")
    for mode in ("sync", "async"):
        print_fn(f"  make_vec, {n_envs} envs, {mode:<5s}  {out[f'make_vec_{mode}']:8.1f}")
    return out


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``python -m evaluation.bench.robot``."""
    parser = argparse.ArgumentParser(prog="python -m evaluation.bench.robot",
                                     description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=7, help="timed repeats per case")
    parser.add_argument("--quick", action="store_true",
                        help="2 repeats of 5 policy steps (200 control steps): a smoke run")
    args = parser.parse_args(argv)
    if args.repeats < 1:
        parser.error(f"--repeats must be >= 1; found {args.repeats}")
    if args.quick:
        benchmark_control(repeats=2, policy_steps=5)
        benchmark_throughput(repeats=1, policy_steps=5)
    else:
        benchmark_control(repeats=args.repeats)
        benchmark_throughput(repeats=max(1, args.repeats // 2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
