"""Benchmark of the natively vectorized environment against ``SyncVectorEnv``.

Run ``python -m evaluation.bench.vector_env [--num-envs N ...] [--steps S] [--repeat R]``;
prints the median environment steps per second (sub-environment steps, ``N`` per
vector step) of ``gym.make_vec(..., vectorization_mode=...)`` for the modes
``"vector_entry_point"`` and ``"sync"``, stepping valid stiffness batches that
change every step (a time-varying policy) and, beside them, one repeated batch
(a constant stiffness; autoreset included when ``S`` exceeds the horizon).
"""

from __future__ import annotations

import argparse
import os
from collections.abc import Sequence
from typing import Any

import gymnasium as gym
import numpy as np
from numpy.typing import NDArray

import spd_envs
from evaluation.bench import machine_line
from evaluation.timing import time_call

__all__ = ["steps_per_second", "main"]


def _batch_env(
    mode: str, num_envs: int, n_steps: int, *, varying: bool, **env_kwargs: Any
) -> tuple[gym.vector.VectorEnv, NDArray[np.float64]]:
    """The environments and ``n_steps`` stiffness batches, shape ``(n_steps, N, 2, 2)``.

    Each environment's stiffness (400 and 100 N/m) has its own orientation; with
    ``varying`` the orientation turns by a degree per step, so no two steps send the
    same batch, as a time-varying policy does; otherwise one batch is repeated.
    """
    envs = gym.make_vec(spd_envs.ENV_ID, num_envs=num_envs, vectorization_mode=mode, **env_kwargs)
    rng = np.random.default_rng(0)
    angle = rng.uniform(0.0, np.pi, num_envs)[None] + (
        np.deg2rad(np.arange(n_steps))[:, None] if varying else 0.0
    )
    angle = np.broadcast_to(angle, (n_steps, num_envs))
    c, s = np.cos(angle), np.sin(angle)
    rot = np.stack([np.stack([c, -s], -1), np.stack([s, c], -1)], -2)
    actions = rot @ np.diag([400.0, 100.0]) @ np.swapaxes(rot, -1, -2)
    envs.reset(seed=0)
    return envs, 0.5 * (actions + np.swapaxes(actions, -1, -2))


def steps_per_second(
    num_envs: int, steps: int = 200, repeat: int = 5, *, varying: bool = True,
    **env_kwargs: Any,
) -> dict[str, float]:
    """Median sub-environment steps per second of each mode, repeats interleaved.

    ``vector_entry_point`` runs ``steps`` vector steps per repeat, ``sync``
    ``steps // 10`` (it is an order of magnitude slower); the two alternate, so
    that the load of a shared machine weighs on both alike. ``varying`` (the
    default) sends a new stiffness batch every step; ``varying=False`` repeats one
    batch, which the vectorized environment recognizes and does not decompose again.
    """
    runs = {}
    for mode, n_steps in (("vector_entry_point", steps), ("sync", max(1, steps // 10))):
        runs[mode] = (_batch_env(mode, num_envs, n_steps, varying=varying, **env_kwargs),
                      n_steps)
    rates: dict[str, list[float]] = {mode: [] for mode in runs}
    for _ in range(repeat):
        for mode, ((envs, actions), n_steps) in runs.items():

            def run() -> None:
                for action in actions:
                    envs.step(action)

            timing = time_call(run, repeat=1, warmup=1)
            rates[mode].append(num_envs * n_steps / timing.median)
    for (envs, _), _ in runs.values():
        envs.close()
    return {mode: float(np.median(r)) for mode, r in rates.items()}


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m evaluation.bench.vector_env")
    parser.add_argument("--num-envs", type=int, nargs="+", default=[16, 256])
    parser.add_argument("--steps", type=int, default=200, help="vector steps per repeat")
    parser.add_argument("--repeat", type=int, default=5, help="timed repeats after a warm-up")
    args = parser.parse_args(argv)
    print(machine_line(gymnasium=gym.__version__))
    print(_load("before"))
    print(
        f"sub-environment steps per second, median of {args.repeat} repeats of "
        f"{args.steps} steps"
    )
    print("{:>6} {:>9} {:>20} {:>14} {:>9}".format(
        "N", "stiffness", "vector_entry_point", "sync", "speed-up"))
    for n in args.num_envs:
        for varying in (True, False):
            rates = steps_per_second(n, args.steps, args.repeat, varying=varying)
            fast, slow = rates["vector_entry_point"], rates["sync"]
            kind = "varying" if varying else "constant"
            print(f"{n:>6} {kind:>9} {fast:>20.0f} {slow:>14.0f} {fast / slow:>8.1f}x")
    print(_load("after"))
    return 0


def _load(when: str) -> str:
    """The load averages, to read the figures of a shared machine by."""
    if not hasattr(os, "getloadavg"):
        return f"load average {when}: not available on this platform"
    one, five, fifteen = os.getloadavg()
    return f"load average {when} (1, 5, 15 min): {one:.2f}, {five:.2f}, {fifteen:.2f}"


if __name__ == "__main__":
    raise SystemExit(main())
