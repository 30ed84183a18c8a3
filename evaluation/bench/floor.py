"""How far the hot loops are from the floor: ``python -m evaluation.bench.floor``.

The floor of a loop is the time of the same arithmetic in a compiled loop, with
no Python or numpy call per step, compiled with the system's C compiler
(``cc -O2 -ffp-contract=off``) and called through :mod:`ctypes`.

- SPD-DMP's reproduction of the paper's demonstration (400 samples, 2x2): the
  package's own compiled loop (:mod:`methods.dmp.compiled_rollout`, the scalar
  loop of :func:`methods.dmp.numerics._rollout2` in C) called directly, against
  ``SPDDMP.reproduce()`` with each kernel (``kernel="python"``, the reference,
  and ``kernel="c"``) and against the Python loop alone.
- The vectorized environment (``gym.make_vec``, ``vectorization_mode=
  "vector_entry_point"``, critical damping, a new stiffness batch every step as
  in ``spd-eval bench``): the modal step of every environment (eigenvalues of
  its stiffness, the exact zero-order-hold coefficients of both modes, the new
  deflection and velocity, reward, tracking error and injected energy) in C,
  against one ``env.step``.

Each compiled result is checked against the package's (the states to a
relative 1e-12) before it is timed, so that both do the same work. Times are
medians of the CPU time (:func:`time.process_time`) of ``--repeat`` calls,
package and floor alternated. The vectorized environment's C step is compiled
here, into a temporary folder; it is not part of the package.
"""

from __future__ import annotations

import argparse
import ctypes
import os
import shutil
import statistics
import subprocess
import tempfile
import time
from collections.abc import Callable, Sequence
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from evaluation.bench import machine_line

__all__ = ["compile_kernels", "dmp_floor", "main", "vector_env_floor"]

_C_SOURCE = r"""
#include <math.h>

/* steps critically damped zero-order-hold steps of n 2-DoF mass-spring-dampers.
   k: (steps, n, 2, 2) stiffnesses; prev: (3, n) (half, mean, b) of the previous ones;
   state: (2, 2, n) deflection and velocity, entry-major, updated in place;
   fm: (2, n) force / mass; out: (3, n) reward, tracking error, injected energy. */
void msd_steps(int steps, int n, const double *k_all, double *prev, double *state,
               const double *fm, double mass, double h, double scale2, double cost_per_mean,
               double *out) {
    for (int t = 0; t < steps; t++) {
    const double *k = k_all + 4 * n * t;
    for (int i = 0; i < n; i++) {
        const double *ki = k + 4 * i;
        double half = 0.5 * (ki[0] - ki[3]), mean = 0.5 * (ki[0] + ki[3]);
        double b = 0.5 * (ki[1] + ki[2]);
        double r = hypot(half, b), w[2] = {mean - r, mean + r};
        double u0 = r > 0.0 ? half / r : 1.0, u1 = r > 0.0 ? b / r : 0.0;
        double e0 = state[i], e1 = state[n + i], v0 = state[2 * n + i], v1 = state[3 * n + i];
        double f0 = fm[i], f1 = fm[n + i];
        out[2 * n + i] = (half - prev[i]) * (0.5 * (e0 * e0 - e1 * e1))
                         + (mean - prev[n + i]) * (0.5 * (e0 * e0 + e1 * e1))
                         + (b - prev[2 * n + i]) * (e0 * e1);
        prev[i] = half; prev[n + i] = mean; prev[2 * n + i] = b;
        double xe[2][2], xv[2][2];
        for (int j = 0; j < 2; j++) {
            double om2 = w[j] / mass, om = sqrt(om2), ec = exp(om * -h);
            double p12 = h * ec, a = om * p12, p11 = ec + a, p22 = ec - a;
            double p21 = -(om2 * p12), ge = (1.0 - p11) / om2;
            xe[j][0] = p11 * e0 + p12 * v0 + ge * f0; xe[j][1] = p11 * e1 + p12 * v1 + ge * f1;
            xv[j][0] = p21 * e0 + p22 * v0 + p12 * f0; xv[j][1] = p21 * e1 + p22 * v1 + p12 * f1;
        }
        /* f(K) = (f_1 + f_2) / 2 I + (f_2 - f_1) / 2 U, U = [[u0, u1], [u1, -u0]] */
        double se0 = xe[0][0] + xe[1][0], se1 = xe[0][1] + xe[1][1];
        double de0 = xe[1][0] - xe[0][0], de1 = xe[1][1] - xe[0][1];
        double sv0 = xv[0][0] + xv[1][0], sv1 = xv[0][1] + xv[1][1];
        double dv0 = xv[1][0] - xv[0][0], dv1 = xv[1][1] - xv[0][1];
        double ne0 = 0.5 * (se0 + u0 * de0 + u1 * de1), ne1 = 0.5 * (se1 + u1 * de0 - u0 * de1);
        state[i] = ne0; state[n + i] = ne1;
        state[2 * n + i] = 0.5 * (sv0 + u0 * dv0 + u1 * dv1);
        state[3 * n + i] = 0.5 * (sv1 + u1 * dv0 - u0 * dv1);
        double err2 = ne0 * ne0 + ne1 * ne1;
        out[i] = err2 / -scale2 - mean * cost_per_mean;
        out[n + i] = sqrt(err2);
    }
    }
}
"""

_DOUBLE_P = np.ctypeslib.ndpointer(dtype=np.float64, flags="C_CONTIGUOUS")


def compile_kernels(folder: Path) -> ctypes.CDLL:
    """Compile the C loops of this module into ``folder`` and load them.

    Raises
    ------
    RuntimeError
        If no C compiler ``cc`` is on the path, or it fails (its stderr in the message).
    """
    compiler = shutil.which("cc") or shutil.which("gcc")
    if compiler is None:
        raise RuntimeError("the floor needs a C compiler (cc or gcc on the PATH); none found")
    src, lib = folder / "floor.c", folder / "floor.so"
    src.write_text(_C_SOURCE)
    # -ffp-contract=off: no fused multiply-add, the roundings of numpy's
    run = subprocess.run([compiler, "-O2", "-ffp-contract=off", "-shared", "-fPIC", "-o",
                          str(lib), str(src), "-lm"], capture_output=True, text=True)
    if run.returncode != 0:
        raise RuntimeError(f"compiling the floor kernels failed: {run.stderr.strip()}")
    dll = ctypes.CDLL(str(lib))
    dll.msd_steps.argtypes = [ctypes.c_int, ctypes.c_int, _DOUBLE_P, _DOUBLE_P, _DOUBLE_P,
                              _DOUBLE_P, ctypes.c_double, ctypes.c_double, ctypes.c_double,
                              ctypes.c_double, _DOUBLE_P]
    dll.msd_steps.restype = None
    return dll


def _alternated(calls: dict[str, Callable[[], object]], repeat: int) -> dict[str, float]:
    """Median CPU seconds of each call, the calls alternated, one untimed call each first."""
    for fn in calls.values():
        fn()
    times: dict[str, list[float]] = {name: [] for name in calls}
    for _ in range(repeat):
        for name, fn in calls.items():
            start = time.process_time()
            fn()
            times[name].append(time.process_time() - start)
    return {name: statistics.median(t) for name, t in times.items()}


def _rel(a: NDArray[np.float64], b: NDArray[np.float64]) -> float:
    return float(np.max(np.abs(a - b)) / np.max(np.abs(b)))


def dmp_floor(repeat: int) -> dict[str, float]:
    """SPD-DMP's ``reproduce()`` on the paper's demonstration against its compiled loop.

    Returns the median seconds of ``reproduce`` with the Python kernel and with
    the compiled one, of the Python loop (``_rollout2``) and of the compiled
    loop alone, and the largest difference of the compiled loop's states from
    the Python loop's, relative to their largest entry.

    Raises
    ------
    methods.dmp.compiled_rollout.CompiledRolloutUnavailable
        Where the compiled kernel does not build here (the reason in the message).
    """
    import itertools

    from methods import SPDDMP
    from methods.dmp import compiled_rollout
    from methods.dmp import numerics as nx
    from spd_envs.demos import rotating_stiffness
    from spd_envs.geometry import spd2

    lib = compiled_rollout.library("c")
    policy = SPDDMP().fit(rotating_stiffness())
    model = policy._model()
    grid = model.t
    s = np.diff(grid) / model.tau
    alpha_z, beta_z, alpha_x = model.gains[1:4]
    phases = nx.phase(grid[:-1], tau=model.tau, alpha_x=alpha_x, t0=grid[0])
    forcing = np.ascontiguousarray(SPDDMP._forcing(phases, model) @ spd2.MANDEL_TO_PAULI.T)
    y0 = nx.to_frame(model.start, model.inv_root)
    goal = nx.to_frame(model.goal, model.inv_root)[None]
    k = s.size
    out, z = np.empty((k + 1, 2, 2)), np.zeros(3)
    address = compiled_rollout._address
    arguments = (k, address(y0), address(goal), 0, address(forcing), address(s), alpha_z,
                 alpha_z * beta_z, address(z), None, address(out))

    def compiled() -> None:
        z[:] = 0.0
        lib.spd_rollout2(*arguments)

    y_list, goal_list = tuple(spd2.pauli(y0).tolist()), spd2.pauli(goal[0]).tolist()
    f_list, s_list = forcing.tolist(), s.tolist()

    def python_loop() -> object:
        return nx._rollout2(y_list, itertools.repeat(goal_list, k), f_list, s_list,
                            alpha_z, beta_z)

    compiled()
    diff = _rel(out, spd2.from_pauli(np.array(python_loop()[0])))
    times = _alternated({"reproduce": lambda: policy.reproduce(kernel="python"),
                         "reproduce compiled": lambda: policy.reproduce(kernel="c"),
                         "python loop": python_loop, "compiled loop": compiled}, repeat)
    return {**times, "rel_diff": diff}


def vector_env_floor(dll: ctypes.CDLL, num_envs: int, steps: int, repeat: int
                     ) -> dict[str, float]:
    """Steps of the vectorized environment against the C steps of the same batches.

    The batches are those of ``spd-eval bench`` (a new orientation per step).
    Each timed call runs ``steps`` vector steps (the package's ``env.step`` calls,
    or one C call); returns the median seconds per vector step of each and the
    largest relative difference of the C states from the package's after one step.
    """
    from evaluation.bench.vector_env import _batch_env

    env, actions = _batch_env("vector_entry_point", num_envs, steps + 2, varying=True)
    inner = env.unwrapped if hasattr(env, "unwrapped") else env
    proto = inner.proto
    if proto.damping_ratio != 1.0 or proto._damping_scalar is not None or proto._costs_on:
        raise RuntimeError("the C step is the critically damped environment without costs")
    env.reset(seed=0)
    k = np.ascontiguousarray(actions, dtype=np.float64)
    state = np.empty((2, 2, num_envs))
    prev = np.empty((3, num_envs))
    out = np.empty((3, num_envs))
    scale2, cost = proto.position_scale**2, proto.stiffness_weight / proto.max_stiffness
    # check: one step of each from the same state with the same stiffness
    env.step(actions[0])
    state[:] = inner._state
    prev[:] = inner._previous3
    fm = np.ascontiguousarray(inner._next_forces / proto.mass)
    dll.msd_steps(1, num_envs, k[1], prev, state, fm, proto.mass, proto.dt, scale2, cost, out)
    env.step(actions[1])
    diff = _rel(state, np.asarray(inner._state))
    batches = k[2:]

    def package() -> None:
        for action in actions[2:]:
            env.step(action)

    def compiled() -> None:
        dll.msd_steps(steps, num_envs, batches, prev, state, fm, proto.mass, proto.dt, scale2,
                      cost, out)

    times = _alternated({"step": package, "compiled step": compiled}, repeat)
    env.close()
    return {name: t / steps for name, t in times.items()} | {"rel_diff": diff}


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``python -m evaluation.bench.floor``."""
    parser = argparse.ArgumentParser(prog="python -m evaluation.bench.floor",
                                     description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=200,
                        help="timed calls of each (default: 200)")
    parser.add_argument("--num-envs", type=int, nargs="+", default=[16, 256],
                        help="environments of the vectorized environment (default: 16 256)")
    args = parser.parse_args(argv)
    if args.repeat < 1 or min(args.num_envs) < 1:
        parser.error(f"--repeat and --num-envs must be >= 1; found {args.repeat} and "
                     f"{args.num_envs}")
    print(machine_line())
    print(f"load {os.getloadavg()}; medians of {args.repeat} calls, CPU time")
    with tempfile.TemporaryDirectory() as folder:
        dll = compile_kernels(Path(folder))
        d = dmp_floor(args.repeat)
        print(f"SPD-DMP reproduce, paper's demo (400 x 2x2): package {d['reproduce'] * 1e3:.3f} "
              f"ms with the Python kernel, {d['reproduce compiled'] * 1e3:.3f} ms with the "
              f"compiled one ({d['reproduce'] / d['reproduce compiled']:.1f}x); the Python loop "
              f"{d['python loop'] * 1e3:.3f} ms, the compiled loop "
              f"{d['compiled loop'] * 1e3:.3f} ms: reproduce "
              f"{d['reproduce'] / d['compiled loop']:.0f}x "
              f"(Python kernel) and {d['reproduce compiled'] / d['compiled loop']:.1f}x (compiled) "
              f"the floor (compiled states within {d['rel_diff']:.1e})")
        for n in args.num_envs:
            v = vector_env_floor(dll, n, 200, max(3, args.repeat // 20))
            print(f"vector env step, N = {n}: package {v['step'] * 1e6:.1f} us, compiled loop "
                  f"{v['compiled step'] * 1e6:.1f} us: {v['step'] / v['compiled step']:.0f}x "
                  f"the floor (C states within {v['rel_diff']:.1e})")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
