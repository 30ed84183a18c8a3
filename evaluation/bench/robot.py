"""Cost of the Panda's control loop: ``python -m evaluation.bench.robot [--repeats N]``.

Side by side, alternating within each repeat, medians over repeats (needs the
``robot`` extra), on the surface slide under the task-aligned stiffness. The
control-step figures are CPU time of this process (``time.process_time``: on a
shared machine the time the process waits for a core is not counted), the
throughput is wall time (``make_vec`` async steps in subprocesses):

- per control step (1 ms of simulated time): the bare physics, ``mj_step``
  replaying the torques the environment applied (the same trajectory and
  contacts, one torque-vector copy per step); ``mj_step1`` + the impedance
  controller (Python) + ``mj_step2`` on that trajectory and the controller alone
  (the difference); then for the environment's Python control loop and its
  compiled one (``control_loop="python"`` and ``"c"``): the control loop of a
  policy step (controller, model updates, logs, contact wrench and its filter)
  and a whole policy step of the environment (the loop, the action's check,
  metrics, reward, observation), per control step;
- environment throughput: policy steps per second of one environment and of
  ``gym.make_vec`` with 8 environments, sync and async, with each loop.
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
    press into the surface and the start of the rest on it). The Python and the
    compiled control loop side by side (the compiled one left out, with the
    reason printed, where it does not build).
    """
    import mujoco

    from spd_envs.robot.compiled_loop import CompiledLoopUnavailable
    from spd_envs.robot.surface_slide import PandaSurfaceSlideEnv

    envs = {"python": PandaSurfaceSlideEnv(control_loop="python")}
    try:
        envs["c"] = PandaSurfaceSlideEnv(control_loop="c")
    except CompiledLoopUnavailable as exc:
        print_fn(f"compiled loop unavailable, timing the Python loop only: {exc}")
    env = envs["python"]
    m, d, ctrl = env.model, env.data, env.controller
    stiffness = _stiffness()
    steps = policy_steps * env.control_steps
    applied = d.ctrl[:7]

    def start(env: PandaSurfaceSlideEnv) -> None:
        env.reset(seed=0, options={"offset": 0.0})

    def policy(env: PandaSurfaceSlideEnv) -> float:
        start(env)
        t0 = time.process_time()
        for _ in range(policy_steps):
            env.step(stiffness)
        return (time.process_time() - t0) / steps

    def loop(env: PandaSurfaceSlideEnv) -> float:
        run = env._control_loop if env.control_loop == "python" else env._compiled_control_loop
        start(env)
        t0 = time.process_time()
        for p in range(policy_steps):
            env.controller._hold(stiffness)
            run(p * env.control_steps)
        return (time.process_time() - t0) / steps

    # the torques of the environment's run: every loop below follows its trajectory
    start(env)
    torques = []
    for _ in range(policy_steps):
        env.step(stiffness)
        torques.append(env._torques.copy())
    rows = list(np.concatenate(torques))
    final = d.qpos.copy()

    def bare() -> float:
        start(env)
        t0 = time.process_time()
        for row in rows:
            applied[:] = row
            mujoco.mj_step(m, d)
        return (time.process_time() - t0) / steps

    def controlled() -> float:
        start(env)
        ctrl.set_stiffness(stiffness)
        ref_x, ref_v, rot = env.reference_position, env.reference_velocity, env.orientation
        t0 = time.process_time()
        for k in range(steps):
            mujoco.mj_step1(m, d)
            ctrl.torque(d, ref_x[k], rot, ref_v[k], out=applied)
            mujoco.mj_step2(m, d)
        return (time.process_time() - t0) / steps

    cases: dict[str, tuple[Callable[[], float], PandaSurfaceSlideEnv]] = {
        "bare": (bare, env), "controlled": (controlled, env),
    }
    for name, e in envs.items():
        cases[f"loop_{name}"] = (lambda e=e: loop(e), e)
        cases[f"env_{name}"] = (lambda e=e: policy(e), e)
    runs: dict[str, list[float]] = {name: [] for name in cases}
    for name, (fn, e) in cases.items():  # warm-up, and all follow one trajectory
        fn()
        if not np.array_equal(e.data.qpos, final):
            raise RuntimeError(f"the {name} loop left the environment's trajectory")
    for _ in range(repeats):
        for name, (fn, _) in cases.items():
            runs[name].append(fn())
    med = {k: 1e6 * statistics.median(v) for k, v in runs.items()}
    base = med["bare"]
    controller = statistics.median(
        1e6 * (c - b) for b, c in zip(runs["bare"], runs["controlled"])
    )
    out = {
        "mj_step_us": base,
        "step1_controller_step2_us": med["controlled"],
        "controller_us": controller,
        "controller_over_mj_step": controller / base,
    }
    for name in envs:
        over = statistics.median(
            1e6 * (c - b) for b, c in zip(runs["bare"], runs[f"loop_{name}"])
        )
        out[f"loop_{name}_us"] = med[f"loop_{name}"]
        out[f"loop_{name}_over_mj_step"] = over / base
        out[f"env_{name}_us"] = med[f"env_{name}"]
        out[f"env_{name}_over_physics"] = med[f"env_{name}"] / base
    default = "c" if "c" in envs else "python"
    out["env_per_control_step_us"] = out[f"env_{default}_us"]
    out["policy_step_over_physics"] = out[f"env_{default}_over_physics"]
    print_fn(f"per control step (1 ms simulated), CPU time, median of {repeats} repeats of "
             f"{steps} steps ({policy_steps} policy steps), the cases alternating")
    print_fn(f"  bare mj_step (replayed torques)            {base:8.1f} us")
    print_fn(f"  mj_step1 + controller + mj_step2 (Python)  {med['controlled']:8.1f} us; "
             f"the controller alone {controller:.1f} us "
             f"({out['controller_over_mj_step']:.2f} x mj_step)")
    print_fn(f"  {'':42s}{'Python loop':>16s}{'compiled loop':>18s}")

    def row(label: str, key: str, ratio: str, target: str) -> None:
        cells = []
        for name in ("python", "c"):
            if name in envs:
                us, times = out[f"{key}_{name}_us"], out[f"{key}_{name}_{ratio}"]
                cells.append(f"{us:7.1f} us ({times:.2f} x)")
            else:
                cells.append("unavailable")
        print_fn(f"  {label:42s}{cells[0]:>16s}{cells[1]:>18s}   target {target}")

    row("control loop (controller, logs, filter)", "loop", "over_mj_step", "<= 1 x over mj_step")
    print_fn("    (the ratio: the loop minus the bare mj_step, against mj_step)")
    row("environment, policy step per control step", "env", "over_physics", "<= 2 x physics")
    for e in envs.values():
        e.close()
    return out


def benchmark_throughput(
    repeats: int = 3, policy_steps: int = 25, n_envs: int = 8,
    print_fn: Callable[[str], None] = print, control_loop: str = "auto",
) -> dict[str, float]:
    """Print and return policy steps per second: one env, ``make_vec`` sync and async,
    with the environments' ``control_loop`` (``auto``, ``c`` or ``python``)."""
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

    env = gym.make(ENV_ID, control_loop=control_loop)
    loop = env.unwrapped.control_loop
    out["one_env"] = rate(env, stiffness, 1)
    env.close()
    batch = np.stack([stiffness] * n_envs)
    for mode in ("sync", "async"):
        envs = gym.make_vec(ENV_ID, num_envs=n_envs, vectorization_mode=mode,
                            control_loop=control_loop)
        out[f"make_vec_{mode}"] = rate(envs, batch, n_envs)
        envs.close()
    label = "compiled" if loop == "c" else "Python"
    print_fn(f"policy steps per second (40 ms of simulated time each), {label} control loop, "
             f"wall time, median of {repeats}")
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
        control = benchmark_control(repeats=2, policy_steps=5)
        loops = ["c", "python"] if "loop_c_us" in control else ["python"]
        for loop in loops:
            benchmark_throughput(repeats=1, policy_steps=5, control_loop=loop)
    else:
        control = benchmark_control(repeats=args.repeats)
        loops = ["c", "python"] if "loop_c_us" in control else ["python"]
        for loop in loops:
            benchmark_throughput(repeats=max(1, args.repeats // 2), control_loop=loop)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
