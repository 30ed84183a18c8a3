"""Speed of SDS-RM at the size of an R-LASA shape.

Run ``python -m evaluation.bench.sds_rm`` (``--repeat N``, ``--spec SPEC``,
``--shape NAME``): fits SDS-RM (``sds-rm`` with its defaults, or another
spec such as ``sds-rm-15``) to 4 demonstrations of 1,000 2x2 samples (seeded
curved approaches to a goal, the size of an R-LASA shape, no extra needed;
or the R-LASA shape ``NAME``, which needs the ``lasa`` extra) and
prints the median wall-clock times (:func:`evaluation.timing.time_call`, one
call at a time in this process) of ``fit``, of a 1,000-step ``reproduce``
and of ``reset`` + 1,000 online ``act`` calls. Targets: fit <= 1 s, a
1,000-step rollout <= 20 ms; ``spd-eval bench`` checks them in its
``bench_targets`` table (:data:`evaluation.bench.study.TARGETS`).
"""

from __future__ import annotations

import argparse
import os
from collections.abc import Sequence

import numpy as np
import pandas as pd

from evaluation.timing import time_call
from methods import registry
from spd_envs import Demonstration
from spd_envs.manifold import exp_map, mat, random_spd, sqrtm

__all__ = ["N_DEMOS", "N_SAMPLES", "bench_sds_rm", "main", "synthetic_demos"]

#: Demonstrations and samples of an R-LASA shape.
N_DEMOS, N_SAMPLES = 4, 1000


def synthetic_demos(
    n_demos: int = N_DEMOS, n_samples: int = N_SAMPLES, *, dt: float = 0.003, seed: int = 0
) -> list[Demonstration]:
    """Curved approaches to a random goal from nearby starts (every draw from ``seed``).

    In whitened coordinates at the goal :math:`G`, demonstration ``d`` is
    :math:`y_d(u) = (1 - u)^2 (a_d + \\sin(\\pi u)\\, b_d)`, :math:`u \\in [0, 1]`,
    with start :math:`a_d` and bend :math:`b_d` drawn near fixed vectors, and
    :math:`X = \\mathrm{Exp}_G(G^{1/2} mat(y) G^{1/2})`.
    """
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


def bench_sds_rm(
    repeat: int = 11, spec: str = "sds-rm", seed: int = 0, shape: str | None = None
) -> pd.DataFrame:
    """Median times of SDS-RM's fit, 1,000-step rollout and 1,000 ``act`` calls.

    Parameters
    ----------
    repeat : int
        Timed repeats of fit and reproduce after one warm-up call (a fifth
        of them, at least 3, for the online rollout).
    spec : str
        Method spec (:func:`methods.parse_spec`), ``"sds-rm"`` by default.
    seed : int
        Seed of the synthetic demonstrations and of the method's EM.
    shape : str, optional
        An R-LASA shape (:func:`evaluation.experiments.rlasa.dataset.load`) instead of
        the synthetic demonstrations.

    Returns
    -------
    pandas.DataFrame
        One row: ``method``, ``data``, ``n_demos``, ``n_samples``, ``fit_s_median``,
        ``fit_s_min``, ``fit_s_max``, ``reproduce_s_median``,
        ``reproduce_s_max``, ``act_1000_s_median``.
    """
    name, params = registry.parse_spec(spec)
    if registry.accepts(name, "random_state"):
        params["random_state"] = seed
    if shape is None:
        demos = synthetic_demos(seed=seed)
    else:
        from evaluation.datasets import rlasa

        demos = rlasa.load(shape)
    model = registry.make(name, **params).fit(demos)
    t, start = demos[0].t, demos[0].X[0]
    dt = float(t[1] - t[0])

    def online() -> None:
        model.reset(dt=dt, start=start)
        for _ in range(t.size):
            model.act()

    fit = time_call(lambda: registry.make(name, **params).fit(demos), repeat=repeat, warmup=1)
    rep = time_call(lambda: model.reproduce(t, start=start), repeat=repeat, warmup=1)
    act = time_call(online, repeat=max(3, repeat // 5), warmup=1)
    return pd.DataFrame([{
        "method": spec, "data": "synthetic" if shape is None else f"R-LASA {shape}",
        "n_demos": len(demos), "n_samples": demos[0].n_samples,
        "fit_s_median": fit.median, "fit_s_min": fit.min, "fit_s_max": fit.max,
        "reproduce_s_median": rep.median, "reproduce_s_max": rep.max,
        "act_1000_s_median": act.median,
    }])


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m evaluation.bench.sds_rm``: print :func:`bench_sds_rm`'s medians."""
    parser = argparse.ArgumentParser(
        prog="python -m evaluation.bench.sds_rm", description=__doc__.splitlines()[0]
    )
    parser.add_argument("--repeat", type=int, default=11, help="timed repeats (default 11)")
    parser.add_argument("--spec", default="sds-rm", help="method spec (default sds-rm)")
    parser.add_argument("--shape", help="an R-LASA shape instead of the synthetic data "
                        "(needs the lasa extra)")
    args = parser.parse_args(argv)
    if args.repeat < 1:
        parser.error(f"--repeat must be >= 1; found {args.repeat}")
    row = bench_sds_rm(args.repeat, args.spec, shape=args.shape).iloc[0]
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    print(f"{args.spec}, {row.data}: {row.n_demos} x {row.n_samples} samples of 2x2, medians over "
          f"{args.repeat} repeats (1-min load average {load:.2f} on {os.cpu_count()} CPUs)")
    print(f"  fit                  {1e3 * row.fit_s_median:9.1f} ms   (target <= 1000 ms)")
    print(f"  reproduce 1000 steps {1e3 * row.reproduce_s_median:9.2f} ms   (target <= 20 ms)")
    print(f"  reset + 1000 act     {1e3 * row.act_1000_s_median:9.1f} ms")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
