"""Speed and accuracy of the three baselines beside SPD-DMP on the paper's demonstration.

Run ``python -m evaluation.bench.baselines`` (``--repeat N``, ``--batch B``):
prints, per DMP with its default hyper-parameters on ``rotating_stiffness()``
(400 samples of 2x2, dt = 0.01 s), the median wall-clock time of ``fit``, of
one ``reproduce`` (400 steps), of a batch of ``B`` goals, and of ``reset`` +
400 ``act`` calls (:func:`evaluation.timing.time_call`, one call at a time in
this process), then the mean Log-Euclidean reproduction error. Targets of the
baselines: fit <= 2 ms, reproduce <= 5 ms, error <= 1e-4.
"""

from __future__ import annotations

import argparse
from collections.abc import Sequence

import pandas as pd

from evaluation.experiments.generalize.runner import DEFAULT_METHODS
from evaluation.timing import time_call
from methods import registry
from spd_envs import manifold
from spd_envs.mass_spring_damper.demos import rotating_stiffness

__all__ = ["bench_baselines"]


def bench_baselines(repeat: int = 31, batch: int = 100) -> pd.DataFrame:
    """Time and check the four DMPs; print and return one row per method.

    Parameters
    ----------
    repeat : int
        Timed repeats of fit and reproduce (a fifth of them, at least 3, for
        the batch and the online rollout), after 2 warm-up calls.
    batch : int
        Goals of the batched reproduction (drawn with seed 0).

    Returns
    -------
    pandas.DataFrame
        ``method``, ``fit_ms``, ``reproduce_ms``, ``batch_ms``, ``act_400_ms``
        (medians) and ``error_mean``.
    """
    demo = rotating_stiffness()
    goals = manifold.random_spd(2, batch, rng=0, cond=4.0, scale=100.0)
    few = max(3, repeat // 5)
    rows = []
    for name in DEFAULT_METHODS:
        policy = registry.make(name).fit(demo)

        def online(policy=policy) -> None:
            policy.reset(dt=0.01)
            for _ in range(demo.n_samples):
                policy.act()

        fit = time_call(lambda: registry.make(name).fit(demo), repeat=repeat, warmup=2)
        rep = time_call(policy.reproduce, repeat=repeat, warmup=2)
        many = time_call(lambda: policy.reproduce(goal=goals), repeat=few, warmup=1)
        act = time_call(online, repeat=few, warmup=1)
        rows.append({
            "method": name,
            "fit_ms": 1e3 * fit.median,
            "reproduce_ms": 1e3 * rep.median,
            f"batch_{batch}_ms": 1e3 * many.median,
            "act_400_ms": 1e3 * act.median,
            "error_mean": float(manifold.log_euclidean(policy.reproduce(), demo.X).mean()),
        })
    table = pd.DataFrame(rows)
    print(f"rotating_stiffness() (400 samples, 2x2), default hyper-parameters; medians of "
          f"{repeat} repeats ({few} for the batch and act), one call at a time")
    print(table.to_string(index=False, float_format=lambda v: f"{v:.4g}"))
    print("targets of the baselines: fit <= 2 ms, reproduce <= 5 ms, error_mean <= 1e-4")
    return table


def main(argv: Sequence[str] | None = None) -> None:
    """Command-line entry point."""
    parser = argparse.ArgumentParser(prog="python -m evaluation.bench.baselines")
    parser.add_argument("--repeat", type=int, default=31)
    parser.add_argument("--batch", type=int, default=100)
    args = parser.parse_args(argv)
    bench_baselines(repeat=args.repeat, batch=args.batch)


if __name__ == "__main__":
    main()
