"""Cost of the Panda's control loop: ``python -m evaluation.bench.robot [--repeats N]``.

Side by side, alternating within each repeat, medians over repeats (needs the
``robot`` extra):

- per control step (1 ms of simulated time) on the surface-slide scene: the bare
  ``mj_step`` with constant torques, ``mj_step1`` + the impedance controller +
  ``mj_step2``, the controller alone (the difference), and a whole policy step
  of the environment divided by its control steps (controller, contact wrench,
  force filter, metrics);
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
    repeats: int = 7, steps: int = 1000, print_fn: Callable[[str], None] = print
) -> dict[str, float]:
    """Print and return the median microseconds per control step of each loop."""
    import mujoco

    from spd_envs.robot.surface_slide import PandaSurfaceSlideEnv

    env = PandaSurfaceSlideEnv()
    m, d = env.model, env.data
    stiffness = _stiffness()

    def start() -> None:
        env.reset(seed=0, options={"offset": 0.0})
        mujoco.mj_forward(m, d)

    def bare() -> float:
        start()
        d.ctrl[:7] = d.qfrc_bias[:7]
        t0 = time.perf_counter()
        for _ in range(steps):
            mujoco.mj_step(m, d)
        return (time.perf_counter() - t0) / steps

    def controlled() -> float:
        start()
        ctrl = env.controller
        ctrl.set_stiffness(stiffness)
        ref_x, ref_v, rot = env.reference_position, env.reference_velocity, env.orientation
        t0 = time.perf_counter()
        for k in range(steps):
            mujoco.mj_step1(m, d)
            d.ctrl[:7] = ctrl.torque(d, ref_x[k], rot, ref_v[k])
            mujoco.mj_step2(m, d)
        return (time.perf_counter() - t0) / steps

    n_policy = max(1, steps // env.control_steps)

    def policy() -> float:
        start()
        t0 = time.perf_counter()
        for _ in range(n_policy):
            env.step(stiffness)
        return (time.perf_counter() - t0) / (n_policy * env.control_steps)

    runs: dict[str, list[float]] = {"bare": [], "controlled": [], "policy": []}
    for fn in (bare, controlled, policy):  # warm-up
        fn()
    for _ in range(repeats):
        runs["bare"].append(bare())
        runs["controlled"].append(controlled())
        runs["policy"].append(policy())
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
    print_fn(f"per control step (1 ms simulated), median of {repeats} repeats of {steps} steps")
    print_fn(f"  bare mj_step                      {out['mj_step_us']:8.1f} us")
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
                        help="2 repeats of 200 control steps, 5 policy steps: a smoke run")
    args = parser.parse_args(argv)
    if args.repeats < 1:
        parser.error(f"--repeats must be >= 1; found {args.repeats}")
    if args.quick:
        benchmark_control(repeats=2, steps=200)
        benchmark_throughput(repeats=1, policy_steps=5)
    else:
        benchmark_control(repeats=args.repeats)
        benchmark_throughput(repeats=max(1, args.repeats // 2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
