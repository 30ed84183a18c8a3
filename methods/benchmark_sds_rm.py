"""Timing benchmark of :class:`methods.SDSRM` at the size of an R-LASA shape.

Run ``python -m methods.benchmark_sds_rm``: it fits SDS-RM to 4 demonstrations
of 1000 2x2 samples (curved approaches to a goal, the size of an R-LASA shape)
and prints the median wall-clock times of ``fit`` and of a 1000-step
``reproduce``, and of 1000 online :meth:`~methods.SDSRM.act` calls.
"""

from __future__ import annotations

import argparse
import os
import time
from collections.abc import Callable

import numpy as np

from methods.sds_rm import SDSRM
from spd_envs import Demonstration
from spd_envs.manifold import exp_map, mat, random_spd, sqrtm


def _median_seconds(fn: Callable[[], object], repeats: int) -> float:
    fn()
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        fn()
        times.append(time.perf_counter() - start)
    return float(np.median(times))


def synthetic_demos(
    n_demos: int = 4, n_samples: int = 1000, *, dt: float = 0.003, seed: int = 0
) -> list[Demonstration]:
    """Curved approaches to a random goal from nearby starts (seeded)."""
    rng = np.random.default_rng(seed)
    goal = random_spd(2, rng=rng, cond=4.0, scale=50.0)
    root = sqrtm(goal)
    u = np.linspace(0.0, 1.0, n_samples)[:, None]
    demos = []
    for _ in range(n_demos):
        start = np.array([-0.4, 0.2, -0.45]) + 0.05 * rng.standard_normal(3)
        bend = np.array([0.1, 0.5, -0.2]) + 0.05 * rng.standard_normal(3)
        y = (1.0 - u) ** 2 * (start + np.sin(np.pi * u) * bend)
        demos.append(
            Demonstration(t=dt * np.arange(n_samples), X=exp_map(goal, root @ mat(y) @ root))
        )
    return demos


def benchmark_sds_rm(repeats: int = 10, **params: object) -> dict[str, float]:
    """Median times (ms) of fit, a 1000-step reproduce and 1000 act calls.

    Parameters
    ----------
    repeats : int
        Timed repetitions after one warm-up run.
    **params
        Hyper-parameters of :class:`~methods.SDSRM`.

    Returns
    -------
    dict
        ``fit_ms``, ``reproduce_ms``, ``act_1000_ms``.
    """
    demos = synthetic_demos()
    model = SDSRM(**params).fit(demos)  # type: ignore[arg-type]
    t, start = demos[0].t, demos[0].X[0]

    def online() -> None:
        model.reset(dt=float(t[1] - t[0]), start=start)
        for _ in range(t.size):
            model.act()

    return {
        "fit_ms": 1e3 * _median_seconds(lambda: SDSRM(**params).fit(demos), repeats),  # type: ignore[arg-type]
        "reproduce_ms": 1e3 * _median_seconds(lambda: model.reproduce(t, start=start), repeats),
        "act_1000_ms": 1e3 * _median_seconds(online, max(1, repeats // 5)),
    }


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=10)
    args = parser.parse_args(argv)
    rows = benchmark_sds_rm(args.repeats)
    print(
        f"SDS-RM, 4 x 1000 samples of 2x2, medians over {args.repeats} runs "
        f"(1-min load average {os.getloadavg()[0]:.2f} on {os.cpu_count()} CPUs)"
    )
    for key, value in rows.items():
        print(f"{key:>14} {value:9.2f}")


if __name__ == "__main__":
    main()
