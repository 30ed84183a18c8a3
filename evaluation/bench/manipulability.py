"""Benchmark of manipulability tracking on the Panda at 1 kHz.

Run ``python -m evaluation.bench.manipulability [--seconds S] [--repeat R]``; prints
the median wall and CPU time over repeats of ``S`` seconds of control at 1 kHz
(:func:`spd_envs.robot.manipulability.track`: the arm's kinematics from MuJoCo, the
ellipsoid, the manipulability Jacobian, the logarithm, the damped inverses and the
joint clamping at every step) for each controller, in the compiled loop
(``control_loop="c"``, the default where it builds: with the Panda's own kinematics
function, and per step after a kinematics function in Python) and the numpy loop
(``"python"``), their repeats alternated, with the real-time factors, and the cost
of one step's parts in each.
"""

from __future__ import annotations

import argparse
import time
from collections.abc import Callable, Sequence

import numpy as np

from evaluation.report import machine_info
from spd_envs.robot import compiled_tracking
from spd_envs.robot import manipulability as mm
from spd_envs.robot.kinematics import PandaModel

RATE = 1000.0
#: A configuration whose tip ellipsoid is at affine-invariant distance 2.0 from home's.
Q_DESIRED = (-0.641, -0.050, 0.165, -1.031, 0.882, 1.672, 0.058)

def _timed(fn: Callable[[], object], repeat: int) -> tuple[float, float]:
    """Median wall and CPU (process) seconds of ``fn()`` over ``repeat`` calls after a warm-up.

    The CPU time is printed beside the wall time because on a shared machine the
    wall time counts the other jobs' share of the cores too.
    """
    return _timed_alternating([fn], repeat)[0]


def _timed_alternating(fns: Sequence[Callable[[], object]],
                       repeat: int) -> list[tuple[float, float]]:
    """:func:`_timed` of each of ``fns``, their calls alternated (the load hits all alike)."""
    for fn in fns:
        fn()
    wall: list[list[float]] = [[] for _ in fns]
    cpu: list[list[float]] = [[] for _ in fns]
    for _ in range(repeat):
        for i, fn in enumerate(fns):
            w0, c0 = time.perf_counter(), time.process_time()
            fn()
            wall[i].append(time.perf_counter() - w0)
            cpu[i].append(time.process_time() - c0)
    return [(float(np.median(w)), float(np.median(c))) for w, c in zip(wall, cpu)]


#: The loops timed: the compiled step with MuJoCo's kinematics in the same call (``c``),
#: the compiled step called once per step after a kinematics function in Python
#: (``c/step``, as for any other arm) and the numpy loop (``python``).
LOOPS = ("c", "c/step", "python")
CONTROLLERS = {
    "geometric main": {"mode": "main", "error": "geometric"},
    "euclidean main": {"mode": "main", "error": "euclidean"},
    "geometric secondary": {"mode": "secondary", "error": "geometric"},
    "geometric secondary, task-priority": {"mode": "secondary", "error": "geometric",
                                           "nullspace": "task-priority"},
    "posture only": {"mode": "posture"},
}


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m evaluation.bench.manipulability")
    parser.add_argument("--seconds", type=float, default=1.0, help="control time per run")
    parser.add_argument("--repeat", type=int, default=7, help="timed repeats after a warm-up")
    args = parser.parse_args(argv)
    panda = PandaModel()
    n_steps = int(round(args.seconds * RATE))
    desired = mm.manipulability(panda.jacobian(np.asarray(Q_DESIRED)))
    x0 = panda.tip_position(panda.q_home)
    circle = 0.05 * np.stack([np.zeros(n_steps), np.sin(np.linspace(0, 2 * np.pi, n_steps)),
                              1 - np.cos(np.linspace(0, 2 * np.pi, n_steps))], axis=1)
    target = x0 + circle
    machine = machine_info()
    print(f"machine: {machine['cpu_model']}, {machine['usable_cpus']} usable cores, "
          f"numpy {np.__version__}")
    print(f"{args.seconds:g} s of control at {RATE:g} Hz ({n_steps} steps), median of "
          f"{args.repeat} repeats; the tip follows a 5 cm circle in the secondary modes")
    print("{:<36} {:<7} {:>9} {:>8} {:>11} {:>13}".format(
        "controller", "loop", "wall (s)", "CPU (s)", "CPU / step", "x real (CPU)"))
    for name, kwargs in CONTROLLERS.items():
        ctrl = mm.ManipulabilityController(**kwargs, rest_posture=panda.q_home,
                                           lower=panda.q_min, upper=panda.q_max)
        extra = {} if kwargs["mode"] == "main" else {"target": target}
        runs = []
        for loop in LOOPS:
            kinematics = (panda.tip_kinematics if loop != "c/step"
                          else lambda q: panda.tip_kinematics(q))

            def run(ctrl=ctrl, extra=extra, kinematics=kinematics, loop=loop[:1]):
                return mm.track(kinematics, panda.q_home, ctrl, n_steps=n_steps,
                                dt=1.0 / RATE, desired=desired,
                                control_loop="python" if loop == "p" else "c", **extra)
            runs.append(run)
        for loop, (wall, cpu) in zip(LOOPS, _timed_alternating(runs, args.repeat)):
            print(f"{name:<36} {loop:<7} {wall:>9.4f} {cpu:>8.4f} "
                  f"{cpu / n_steps * 1e6:>8.1f} us {args.seconds / wall:>5.1f}x "
                  f"({args.seconds / cpu:.1f}x)")
    q = panda.q_home
    x, jac = panda.tip_kinematics(q)
    m_now = mm.manipulability(jac)
    jm_t = np.ascontiguousarray(mm.manipulability_jacobian(jac).T)
    # the parts as the numpy loop runs them (the translation ellipsoid's in-place stepper)
    stepper = mm._TranslationStepper(mm.ManipulabilityController(mode="main"), 7)
    out = np.empty(7)
    parts = {
        "kinematics (MuJoCo, from Python)": lambda: panda.tip_kinematics(q),
        "numpy: ellipsoid and J_m": lambda: stepper._ellipsoid(jac),
        "numpy: logarithm Log_M(M_d)": lambda: stepper._log_map(m_now, desired),
        "numpy: damped solve with J_m": lambda: stepper._dls_t(jm_t, np.ones(6), out),
    }
    # the compiled step from Python (one ctypes call: ellipsoid, J_m, logarithm, solve)
    for name, kwargs in (("compiled: geometric main step", {"mode": "main"}),
                         ("compiled: task-priority step",
                          {"mode": "secondary", "nullspace": "task-priority"})):
        kernel = compiled_tracking.Tracker(
            compiled_tracking.load(), mm.ManipulabilityController(**kwargs), q[None].copy(),
            x[None].copy(), np.empty((1, 3, 3)), 1.0 / RATE, desired[None], x[None], None)
        kernel.jac[:] = jac
        parts[name] = lambda kernel=kernel: kernel.step(0)
    print("one step's parts, per call (wall / CPU), medians over repeats of 1000 calls:")
    for name, fn in parts.items():
        def many(fn=fn):
            for _ in range(1000):
                fn()
        wall, cpu = _timed(many, args.repeat)
        print(f"  {name:<34} {wall * 1e3:>7.1f} / {cpu * 1e3:.1f} us")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
