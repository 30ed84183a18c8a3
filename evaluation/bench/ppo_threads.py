"""PPO's wall time by torch thread count: ``python -m evaluation.bench.ppo_threads``.

Trains stable-baselines3's PPO (``MlpPolicy``, its defaults, CPU) through
``SpectralAction`` for ``--steps`` environment steps with torch's default number
of threads and with one thread, the settings alternated so that the load of a
shared machine weighs on both, and prints the median over ``--repeat`` runs of
each with the machine's load averages. Needs the extra ``rl``.
"""

from __future__ import annotations

import argparse
import os
import statistics
import time
from collections.abc import Sequence

__all__ = ["main"]


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m evaluation.bench.ppo_threads",
                                     description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=8192, help="PPO steps per run (8192)")
    parser.add_argument("--repeat", type=int, default=3, help="runs per setting (3)")
    args = parser.parse_args(argv)
    if args.steps < 1 or args.repeat < 1:
        parser.error(f"--steps and --repeat must be >= 1; found {args.steps}, {args.repeat}")
    import gymnasium as gym
    import numpy as np
    import torch
    from stable_baselines3 import PPO

    import spd_envs
    from spd_envs.wrappers import SpectralAction

    default = torch.get_num_threads()
    times: dict[int, list[float]] = {default: [], 1: []}
    print(f"torch {torch.__version__}, {os.cpu_count()} cores, load {os.getloadavg()}")
    for _ in range(args.repeat):
        for threads in times:
            torch.set_num_threads(threads)
            env = SpectralAction(gym.make(spd_envs.ENV_ID, dtype=np.float32), dtype=np.float32)
            tic = time.perf_counter()
            PPO("MlpPolicy", env, seed=0, device="cpu").learn(args.steps)
            times[threads].append(time.perf_counter() - tic)
            print(f"  {threads} thread(s): {times[threads][-1]:.1f} s", flush=True)
    for threads, runs in times.items():
        print(f"{threads} thread(s): median {statistics.median(runs):.1f} s for {args.steps} "
              f"steps over {len(runs)} runs")
    print(f"load after: {os.getloadavg()}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
