"""Benchmark of the batched geometry against a naive composition of ``eigh`` calls.

Run ``python -m evaluation.bench.geometry [--pairs N] [--repeat R]``; prints the
median time over repeats of ``log_map`` on ``N`` pairs for m = 2, 3 and 6.
"""

from __future__ import annotations

import argparse
from collections.abc import Callable, Sequence

import numpy as np

from evaluation.bench import machine_line
from evaluation.timing import time_call
from spd_envs import manifold


def naive_log_map(base: np.ndarray, point: np.ndarray) -> np.ndarray:
    """Log map composed of three ``numpy.linalg.eigh`` calls, as a user would write it."""

    def fn_of(x: np.ndarray, f: Callable[[np.ndarray], np.ndarray]) -> np.ndarray:
        w, v = np.linalg.eigh(x)
        return (v * f(w)[..., None, :]) @ np.swapaxes(v, -1, -2)

    inv_root = fn_of(base, lambda w: 1.0 / np.sqrt(w))
    root = fn_of(base, np.sqrt)
    return root @ fn_of(inv_root @ point @ inv_root, np.log) @ root


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m evaluation.bench.geometry")
    parser.add_argument("--pairs", type=int, default=100_000, help="pairs of matrices")
    parser.add_argument("--repeat", type=int, default=7, help="timed repeats after a warm-up")
    args = parser.parse_args(argv)
    print(machine_line())
    print(f"log_map on {args.pairs} pairs, median of {args.repeat} repeats")
    header = ("m", "spd_envs (s)", "naive eigh (s)", "speed-up", "max |diff|")
    print("{:>3} {:>13} {:>15} {:>9} {:>11}".format(*header))
    for m in (2, 3, 6):
        base = manifold.random_spd(m, args.pairs, rng=0, cond=10.0)
        point = manifold.random_spd(m, args.pairs, rng=1, cond=10.0)
        ours = time_call(lambda: manifold.log_map(base, point), repeat=args.repeat).median
        naive = time_call(lambda: naive_log_map(base, point), repeat=args.repeat).median
        diff = np.abs(manifold.log_map(base, point) - naive_log_map(base, point)).max()
        print(f"{m:>3} {ours:>13.4f} {naive:>15.4f} {naive / ours:>8.1f}x {diff:>11.1e}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
