"""Before/after table of the speed targets: ``python -m evaluation.bench.against OLD_TREE``.

Times the same calls in two source trees, this one and ``OLD_TREE`` (an older
checkout: ``git archive <commit> | tar -x -C OLD_TREE``), and prints one row per
call: the old and new CPU times, their ratio old / new and the target beside it.

Each round starts one fresh interpreter per tree, the two trees in alternating
order (old first in even rounds), so that the load of a shared machine weighs on
both; each interpreter sets up every selected case (untimed), calls it once
untimed, then times ``--repeat`` calls with :func:`time.process_time` (fewer for a
slow case: about ``--budget`` seconds, at least ``--min-repeat`` calls) and
reports their median. A row's figures are the medians over the rounds; ``rounds``
gives the range of the per-round ratios (the noise of this machine).

Groups of cases (``--group``, repeatable):

- ``targets`` (default): the speed targets, SPD-DMP, GMR, the transfer blend and
  SDS-RM on the paper's demonstration and one R-LASA shape (a fit there is the
  ``fit`` call alone, on a policy built untimed);
- ``methods``: the ``bench_methods`` rows of ``spd-eval bench`` (every registered
  method's learning and reproduction of the paper's demonstration; learning
  builds the policy too, as there);
- ``scaling``: its ``bench_scaling`` rows (samples T, size m, goals B);
- ``env``: its ``bench_env`` and ``bench_vector_env`` rows.

``--rlasa`` adds the wall-clock time of ``spd-eval rlasa`` (its defaults, figures
off) in each tree, once, old first (minutes each). ``--kernel python`` (or ``c``)
runs the new tree with ``SPD_DMP_KERNEL`` set to it: SPD-DMP's 2x2 integration
loop in Python (the reference) rather than compiled (``auto``, the default,
compiled where a C compiler builds it); older trees have no compiled loop.

Both trees run with this interpreter and its installed dependencies, each first
on ``PYTHONPATH`` and as the working directory; a worker checks that it imported
the tree it was given. Only calls that both trees offer are used (the helpers of
:mod:`evaluation.bench.study` and the public API).
"""

from __future__ import annotations

import argparse
import json
import os
import re
import statistics
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

__all__ = ["CASES", "Case", "main", "run_worker"]

#: The source tree of this package.
HERE = Path(__file__).resolve().parents[2]


@dataclass(frozen=True)
class Case:
    """One timed call.

    Attributes
    ----------
    key : str
        The name on the command line and in the table.
    group : str
        ``targets``, ``methods``, ``scaling`` or ``env``.
    target : float
        The ratio old / new it must reach (1.0: no slower).
    """

    key: str
    group: str
    target: float


def _study() -> Any:
    from evaluation.bench import study

    return study


def _rlasa_shape() -> Any:
    from evaluation.datasets import rlasa

    return rlasa.load("Angle")


def _fit(method: str, demo: Any) -> Callable[[], object]:
    policy = _study()._policy
    return lambda: policy(method).fit(demo)


def _refit(method: str, demo: Any) -> Callable[[], object]:
    """The fit alone: one policy, built untimed, fitted again at each call."""
    policy = _study()._policy(method)
    return lambda: policy.fit(demo)


def _reproduce(method: str, demo: Any) -> Callable[[], object]:
    return _study()._policy(method).fit(demo).reproduce


def _new_starts(method: str, demos: Any) -> Callable[[], object]:
    """Reproduction of an R-LASA shape from a new start at each call (the blends cache one)."""
    import numpy as np

    from spd_envs import manifold

    fitted = _study()._policy(method).fit(demos)
    starts = iter(manifold.geodesic(demos[0].X[0], demos[1].X[0],
                                    np.linspace(0.01, 0.99, 5000)))
    return lambda: fitted.reproduce(demos[0].t, start=next(starts))


def _new_taus(demo: Any) -> Callable[[], object]:
    """SPD-DMP's reproduction with a new tau (so a new grid of phases) at each call."""
    import itertools

    fitted = _study()._policy("spd-dmp").fit(demo)
    taus = (fitted.tau_ * (1.0 + i * 2.0**-40) for i in itertools.count(1))
    return lambda: fitted.reproduce(tau=next(taus))


def _batch(b: int, batched: bool) -> Callable[[], object]:
    study = _study()
    dmp = study._policy("spd-dmp").fit(study._demo(study.BenchConfig()))
    goals = study._batch_goals(b) if batched else study._batch_goals(1)[0]
    return lambda: dmp.reproduce(goal=goals)


def _env_episode(case: str) -> Callable[[], object]:
    import gymnasium as gym

    from spd_envs import ENV_ID, MassSpringDamperEnv

    study = _study()
    cfg = study.BenchConfig()
    actions = study._demo(cfg, n_samples=cfg.env_steps).X
    env = (MassSpringDamperEnv(horizon=cfg.env_steps) if case == "raw" else
           gym.make(ENV_ID, horizon=cfg.env_steps, max_episode_steps=cfg.env_steps))

    def episode() -> None:
        env.reset(seed=0)
        for action in actions:
            env.step(action)

    return episode


def _vector_steps(mode: str, num_envs: int) -> Callable[[], object]:
    from evaluation.bench.vector_env import _batch_env

    cfg = _study().BenchConfig()
    steps = cfg.vector_steps if mode == "vector_entry_point" else cfg.vector_steps // 10
    env, actions = _batch_env(mode, num_envs, steps, varying=True)

    def run() -> None:
        for action in actions:
            env.step(action)

    return run


def _builders() -> dict[str, tuple[Case, Callable[[], Callable[[], object]]]]:
    """Every case with the function that sets it up in the worker (untimed)."""
    study = _study()
    cfg = study.BenchConfig()
    demo = lambda **kw: study._demo(cfg, **kw)  # noqa: E731 - built lazily, in the worker
    out: dict[str, tuple[Case, Callable[[], Callable[[], object]]]] = {}

    def add(key: str, group: str, target: float, build: Callable[[], Callable[[], object]]
            ) -> None:
        out[key] = (Case(key, group, target), build)

    add("spd-dmp fit, demo", "targets", 2.0, lambda: _refit("spd-dmp", demo()))
    add("spd-dmp reproduce, demo", "targets", 1.5, lambda: _reproduce("spd-dmp", demo()))
    add("spd-dmp reproduce, demo, a new tau each call", "targets", 1.5,
        lambda: _new_taus(demo()))
    add("spd-dmp 1000 goals batched", "targets", 1.5, lambda: _batch(1000, True))
    add("gmr-10 fit, demo", "targets", 2.0, lambda: _refit("gmr-10", demo()))
    add("gmr-10 reproduce, demo", "targets", 2.0, lambda: _reproduce("gmr-10", demo()))
    add("gmr-10 fit, R-LASA Angle", "targets", 5.0, lambda: _refit("gmr-10", _rlasa_shape()))
    add("transfer-blend fit, R-LASA Angle", "targets", 3.0,
        lambda: _refit("transfer-blend", _rlasa_shape()))
    add("transfer-blend reproduce new start, R-LASA Angle", "targets", 10.0,
        lambda: _new_starts("transfer-blend", _rlasa_shape()))
    add("sds-rm fit, R-LASA Angle", "targets", 2.0, lambda: _refit("sds-rm", _rlasa_shape()))
    methods = study.default_methods(cfg)
    for method in methods:
        add(f"methods {method} fit", "methods", 1.0,
            lambda method=method: _fit(method, demo()))
        add(f"methods {method} reproduce", "methods", 1.0,
            lambda method=method: _reproduce(method, demo()))
    for variable, values in (("T", cfg.samples), ("m", cfg.sizes)):
        for value in values:
            for method in study._scaling_methods(methods, cfg):
                kw = {"n_samples": value} if variable == "T" else {"m": value}
                for op, build in (("fit", _fit), ("reproduce", _reproduce)):
                    add(f"scaling {method} {op}, {variable}={value}", "scaling", 1.0,
                        lambda build=build, method=method, kw=kw: build(method, demo(**kw)))
    add("scaling spd-dmp B=1, one (m, m) goal", "scaling", 1.0, lambda: _batch(1, False))
    for b in cfg.batches:
        add(f"scaling spd-dmp B={b}", "scaling", 1.0, lambda b=b: _batch(b, True))
    for case in ("raw", "gym.make"):
        add(f"env {case} 2-DoF episode", "env", 1.0, lambda case=case: _env_episode(case))
    for n in cfg.vector_envs:
        for mode in ("vector_entry_point", "sync"):
            add(f"vector_env N={n} {mode}", "env", 1.0,
                lambda n=n, mode=mode: _vector_steps(mode, n))
    return out


#: The keys of every case, by group (built from :mod:`evaluation.bench.study`'s sizes).
CASES: dict[str, list[str]] = {}


def _cases() -> dict[str, list[str]]:
    if not CASES:
        for key, (case, _) in _builders().items():
            CASES.setdefault(case.group, []).append(key)
    return CASES


def _median_cpu(fn: Callable[[], object], repeat: int, budget: float, min_repeat: int
                ) -> tuple[float, int]:
    start = time.process_time()
    fn()  # untimed: caches, lazy imports
    first = time.process_time() - start
    n = repeat if first * repeat <= budget else max(min_repeat, int(budget / max(first, 1e-9)))
    times = []
    for _ in range(n):
        start = time.process_time()
        fn()
        times.append(time.process_time() - start)
    return statistics.median(times), n


def run_worker(keys: Sequence[str], repeat: int, budget: float, min_repeat: int) -> None:
    """Time ``keys`` in this process and print one JSON line per case.

    The line holds the median CPU seconds, the number of timed calls and the
    file of the ``methods`` package imported (the tree actually timed).
    """
    import warnings

    import methods

    warnings.simplefilter("ignore")  # convergence warnings of the old tree are not results
    builders = _builders()
    for key in keys:
        if key not in builders:  # a method the other tree does not register
            print(json.dumps({"case": key, "seconds": None, "methods": methods.__file__}))
            continue
        fn = builders[key][1]()
        seconds, n = _median_cpu(fn, repeat, budget, min_repeat)
        print(json.dumps({"case": key, "seconds": seconds, "repeat": n,
                          "methods": methods.__file__}), flush=True)


def _worker_env(tree: Path, kernel: str | None = None) -> dict[str, str]:
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(
        [str(tree), *filter(None, [os.environ.get("PYTHONPATH")])])}
    if kernel is not None:
        env["SPD_DMP_KERNEL"] = kernel
    return env


def _run_tree(tree: Path, keys: Sequence[str], args: argparse.Namespace
              ) -> dict[str, float | None]:
    # -P: the script's folder (evaluation/bench, whose modules are named like top-level
    # packages) stays off sys.path; cwd=tree so that the tree, not this one, is imported
    command = [sys.executable, "-P", str(Path(__file__).resolve()),
               "--repeat", str(args.repeat), "--budget", str(args.budget),
               "--min-repeat", str(args.min_repeat), "--worker", *keys]
    run = subprocess.run(command, env=_worker_env(tree, args.kernel), cwd=tree,
                         capture_output=True, text=True)
    if run.returncode != 0:
        raise RuntimeError(f"the worker of {tree} failed (exit {run.returncode}): "
                           f"{run.stderr.strip()[-2000:]}")
    out = {}
    for line in run.stdout.splitlines():
        if not line.startswith("{"):
            continue
        row = json.loads(line)
        if not Path(row["methods"]).resolve().is_relative_to(tree):
            raise RuntimeError(f"the worker of {tree} imported {row['methods']}: another "
                               f"tree shadows it on the path")
        out[row["case"]] = row["seconds"]
    return out


def _rlasa_wall(tree: Path) -> tuple[float, float]:
    """Wall and CPU seconds (children included) of ``spd-eval rlasa --no-plots`` in ``tree``."""
    with tempfile.TemporaryDirectory() as out:
        before = os.times()
        tic = time.perf_counter()
        run = subprocess.run([sys.executable, "-m", "evaluation", "rlasa", "--no-plots",
                              "--out", out], env=_worker_env(tree), cwd=tree,
                             capture_output=True, text=True)
        wall = time.perf_counter() - tic
        after = os.times()
    if run.returncode != 0:
        raise RuntimeError(f"spd-eval rlasa in {tree} failed (exit {run.returncode}): "
                           f"{run.stderr.strip()[-2000:]}")
    return wall, (after.children_user - before.children_user
                  + after.children_system - before.children_system)


def _format_ms(seconds: float) -> str:
    return f"{seconds * 1e3:.3f}" if seconds < 1.0 else f"{seconds * 1e3:.0f}"


def _table(keys: Sequence[str], old: dict[str, list[Any]], new: dict[str, list[Any]],
           targets: dict[str, float]) -> list[str]:
    lines = ["| call | old ms | new ms | old / new | rounds | target | met |",
             "|---|---:|---:|---:|---|---:|---|"]
    for key in keys:
        if None in old[key] or None in new[key]:
            lines.append(f"| {key} | absent from a tree | | | | | |")
            continue
        o, n = statistics.median(old[key]), statistics.median(new[key])
        per_round = [a / b for a, b in zip(old[key], new[key], strict=True)]
        ratio = o / n
        target = targets[key]
        lines.append(f"| {key} | {_format_ms(o)} | {_format_ms(n)} | {ratio:.2f} | "
                     f"{min(per_round):.2f}-{max(per_round):.2f} | "
                     f">= {target:g} | {'yes' if ratio >= target else 'NO'} |")
    return lines


def build_parser() -> argparse.ArgumentParser:
    """The options of ``python -m evaluation.bench.against``."""
    parser = argparse.ArgumentParser(prog="python -m evaluation.bench.against",
                                     description=__doc__.splitlines()[0],
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("old", type=Path, nargs="?", metavar="OLD_TREE",
                        help="the older source tree (holding evaluation/ and methods/)")
    parser.add_argument("--group", action="append", choices=["targets", "methods", "scaling",
                                                             "env"],
                        help="cases to time (repeatable; default: targets)")
    parser.add_argument("--case", metavar="REGEX",
                        help="only the cases of the groups whose name matches REGEX")
    parser.add_argument("--rounds", type=int, default=5,
                        help="fresh interpreters per tree, alternated (default: 5)")
    parser.add_argument("--repeat", type=int, default=15,
                        help="timed calls per case and interpreter (default: 15)")
    parser.add_argument("--budget", type=float, default=1.0,
                        help="seconds of timed calls per slow case (default: 1.0)")
    parser.add_argument("--min-repeat", type=int, default=3,
                        help="fewest timed calls of a slow case (default: 3)")
    parser.add_argument("--rlasa", action="store_true",
                        help="also time spd-eval rlasa end to end in each tree, once")
    parser.add_argument("--kernel", choices=["auto", "python", "c"],
                        help="SPD_DMP_KERNEL for the trees' workers: SPD-DMP's 2x2 loop compiled "
                             "where available (auto, the default) or in Python")
    parser.add_argument("--list", action="store_true", help="list the cases and exit")
    parser.add_argument("--worker", nargs="+", metavar="CASE", help=argparse.SUPPRESS)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``python -m evaluation.bench.against``."""
    parser = build_parser()
    args = parser.parse_args(argv)
    for name in ("rounds", "repeat", "min_repeat"):
        if getattr(args, name) < 1:
            parser.error(f"--{name.replace('_', '-')} must be >= 1; found {getattr(args, name)}")
    if args.worker:
        run_worker(args.worker, args.repeat, args.budget, args.min_repeat)
        return 0
    cases = _cases()
    groups = args.group or ["targets"]
    keys = [k for g in groups for k in cases[g] if args.case is None or re.search(args.case, k)]
    if args.list:
        print("\n".join(keys))
        return 0
    if args.old is None:
        parser.error("OLD_TREE is required (an older checkout: git archive <commit> | "
                     "tar -x -C DIR)")
    old_tree = args.old.resolve()
    if not (old_tree / "evaluation" / "__init__.py").is_file():
        parser.error(f"OLD_TREE must be a source tree holding evaluation/; found {args.old}")
    if not keys:
        parser.error(f"no case of {groups} matches --case {args.case!r} (see --list)")
    trees = {"old": old_tree, "new": HERE}
    print(f"old {old_tree}, new {HERE}: {args.rounds} rounds of fresh interpreters "
          f"alternated, median CPU time of up to {args.repeat} calls (budget {args.budget} s), "
          f"SPD_DMP_KERNEL={args.kernel or os.environ.get('SPD_DMP_KERNEL') or 'auto'}, "
          f"{os.cpu_count()} cores, load {os.getloadavg()}", flush=True)
    times: dict[str, dict[str, list[Any]]] = {t: {k: [] for k in keys} for t in trees}
    for r in range(args.rounds):
        for name in (("old", "new") if r % 2 == 0 else ("new", "old")):
            for key, seconds in _run_tree(trees[name], keys, args).items():
                times[name][key].append(seconds)
        print(f"round {r + 1}/{args.rounds} done, load {os.getloadavg()}", flush=True)
    targets = {k: c.target for k, (c, _) in _builders().items()}
    print("\n".join(_table(keys, times["old"], times["new"], targets)))
    if args.rlasa:
        walls = {name: _rlasa_wall(tree) for name, tree in trees.items()}
        (ow, oc), (nw, nc) = walls["old"], walls["new"]
        print(f"| spd-eval rlasa, wall s | {ow:.0f} | {nw:.0f} | {ow / nw:.2f} | one run | "
              f">= 3 | {'yes' if ow / nw >= 3 else 'NO'} |")
        print(f"(CPU s of spd-eval rlasa: old {oc:.0f}, new {nc:.0f})")
    print(f"load after: {os.getloadavg()}")
    return 0


if __name__ == "__main__":
    if "--worker" in sys.argv:
        # the worker runs from the timed tree: drop the folder of this script if present
        sys.path[:] = [p for p in sys.path if Path(p or ".").resolve() != Path(__file__).parent]
    raise SystemExit(main())
