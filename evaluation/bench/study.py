"""Benchmark and scaling study: ``spd-eval bench [--quick] [--methods SPEC ...] [--out DIR]``.

Also ``python -m evaluation.bench``. Measures, one call at a time in this
process, with :func:`evaluation.timing.time_call` (warm-up, then the median,
min and max over repeats):

1. learning and reproduction of every registered method
   (:func:`evaluation.settings.registered_methods`: the Riemannian GMM/GMR
   with 1, 4, 7 and 10 states, SPD-DMP and the Euclidean, Cholesky and
   Log-Euclidean DMPs, then any other registered method) or of the
   ``--methods`` given, on
   :func:`spd_envs.demos.rotating_stiffness` (400 samples of 2x2), beside the
   paper's Table I;
2. the scaling of each method (GMR at ``scaling_states`` states) with the
   number of samples T (a movement of fixed duration sampled more finely),
   with the matrix size m (the rotating stiffness with ``m`` eigenvalues
   from 400 to 100 N/m), and, for SPD-DMP, with the batch of goals B
   reproduced together; log-log slopes;
3. one environment step (:func:`evaluation.bench.env.time_steps`), and the
   natively vectorized environment against ``vectorization_mode="sync"``
   (:func:`evaluation.bench.vector_env.steps_per_second`);
4. the peak memory of the largest cases, each run in a fresh child process:
   the child's peak resident set size (``resource.getrusage(RUSAGE_SELF)
   .ru_maxrss``, the kernel's high-water mark, which includes the interpreter
   and the imports) before and after the case, and the peak of the memory
   allocated during the case as traced by :mod:`tracemalloc` (numpy reports its
   array buffers to it), in a second, traced run of the same case;
5. with an ``sds-rm`` spec among the methods, SDS-RM's fit and 1,000-step
   rollout at the size of an R-LASA shape (:mod:`evaluation.bench.sds_rm`);
6. the machine: cores, CPU model, numpy and its BLAS, and the load average,
   since other processes running meanwhile slow every figure down.

The speed targets (medians on a 2-core machine, :data:`TARGETS`; times are upper
bounds, speed-ups in :data:`AT_LEAST_UNITS` lower bounds) are checked in the
table ``bench_targets``. A method that fails on a case (say, a matrix
size it does not handle) gets a row whose ``status`` gives the error.
"""

from __future__ import annotations

import argparse
import datetime as _dt
import json
import math
import os
import resource
import subprocess
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, replace
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import pandas as pd

from evaluation.bench.env import time_steps
from evaluation.bench.sds_rm import bench_sds_rm
from evaluation.bench.vector_env import steps_per_second
from evaluation.harness import check_methods, make_policy, table_one
from evaluation.parallel import MissingExtraError
from evaluation.plots import require_matplotlib
from evaluation.report import (
    MANIFEST,
    OutputFolder,
    check_output_folder,
    format_table,
    machine_info,
    package_versions,
    write_manifest,
    write_tables,
)
from evaluation.settings import Settings, registered_methods
from evaluation.timing import time_call
from methods import registry
from spd_envs import ENV_ID, MassSpringDamperEnv, manifold
from spd_envs.mass_spring_damper.demos import rotating_stiffness

__all__ = [
    "AT_LEAST_UNITS", "MAX_SLOPE", "TARGETS", "BenchConfig", "figure_scaling", "loglog_slope",
    "machine_table", "default_methods", "main", "peak_rss_kib", "report_text", "run_bench",
]

DEFAULT_OUT = "spd-eval-bench"

#: Speed targets on a 2-core machine: table key -> (limit, unit). Times are medians.
TARGETS: dict[str, tuple[float, str]] = {
    "SPD-DMP fit, 400 samples 2x2": (2e-3, "s"),
    "SPD-DMP reproduction, 400 steps": (10e-3, "s"),
    "SPD-DMP reproduction, 1000 goals x 400 steps": (2.0, "s"),
    "GMR 10 states fit": (0.1, "s"),
    "GMR 10 states prediction, 400 steps": (10e-3, "s"),
    "environment step (raw 2-DoF)": (50e-6, "s"),
    "Euclidean DMP fit, 400 samples 2x2": (2e-3, "s"),
    "Euclidean DMP reproduction, 400 steps": (5e-3, "s"),
    "Cholesky DMP fit, 400 samples 2x2": (2e-3, "s"),
    "Cholesky DMP reproduction, 400 steps": (5e-3, "s"),
    "Log-Euclidean DMP fit, 400 samples 2x2": (2e-3, "s"),
    "Log-Euclidean DMP reproduction, 400 steps": (5e-3, "s"),
    "vectorized environment, 256 envs, steps/s over sync": (30.0, "x"),
    "SDS-RM fit, 4 x 1000 samples 2x2": (1.0, "s"),
    "SDS-RM rollout, 1000 steps": (20e-3, "s"),
}

#: Units of targets that are lower bounds (a speed-up), not upper bounds (a time).
AT_LEAST_UNITS = frozenset({"x"})

#: "Linear growth in T": the log-log slope of the median wall time between the two
#: largest T at most this. A smaller slope means fixed per-call costs not yet amortized
#: (it tends to 1 from below for a linear cost), a larger one a superlinear cost.
MAX_SLOPE = 1.2


@dataclass(frozen=True)
class BenchConfig:
    """Sizes and repeats of the benchmark.

    Attributes
    ----------
    repeat, warmup : int
        Timed repeats and untimed warm-up calls per case. A case whose first
        call takes longer than ``budget / repeat`` gets fewer repeats (at
        least ``min_repeat``), so that it costs about ``budget`` seconds.
    budget : float
        Seconds of timed calls per case, roughly.
    min_repeat : int
        Fewest repeats of a slow case.
    states : tuple of int
        Numbers of GMM states of the ``gmr`` methods compared by default
        (paper: 1, 4, 7, 10).
    samples : tuple of int
        Numbers of samples T of the scaling study, duration fixed at
        ``duration`` seconds.
    sizes : tuple of int
        Matrix sizes m of the scaling study (at ``base_samples`` samples).
    batches : tuple of int
        Batches of goals B reproduced together by SPD-DMP.
    base_samples : int
        Samples of the paper's demonstration (400 at 10 ms).
    duration : float
        Duration of the movement in seconds, ``(base_samples - 1) * 0.01``
        for the paper's demonstration (the grid is ``duration / (T - 1)``).
    scaling_states : int
        GMM states of the ``gmr`` method in the scaling study.
    env_steps : int
        Steps of one timed environment episode.
    vector_envs : tuple of int
        Numbers of environments N of the vectorized environment against
        ``vectorization_mode="sync"``.
    vector_steps : int
        Vector steps per timed repeat of the vectorized environment (a tenth
        of them for sync).
    """

    repeat: int = 15
    warmup: int = 2
    budget: float = 3.0
    min_repeat: int = 5
    states: tuple[int, ...] = (1, 4, 7, 10)
    samples: tuple[int, ...] = (100, 400, 1000, 4000)
    sizes: tuple[int, ...] = (2, 3, 6)
    batches: tuple[int, ...] = (1, 10, 100, 1000)
    base_samples: int = 400
    duration: float = 3.99
    scaling_states: int = 10
    env_steps: int = 400
    vector_envs: tuple[int, ...] = (16, 256)
    vector_steps: int = 200

    @classmethod
    def quick(cls) -> BenchConfig:
        """``--quick``: two repeats, small sizes; a few seconds, for tests."""
        return replace(
            cls(), repeat=2, warmup=1, budget=0.2, min_repeat=2, states=(1, 4),
            samples=(50, 100, 200), sizes=(2, 3), batches=(1, 10), base_samples=100,
            scaling_states=4, env_steps=50, vector_envs=(16,), vector_steps=20,
        )


def loglog_slope(x: Sequence[float], y: Sequence[float]) -> float:
    """Least-squares slope of :math:`\\log y` against :math:`\\log x`.

    A cost :math:`y = c\\, x^p` has slope :math:`p`; NaN for fewer than two points.
    """
    x, y = np.asarray(x, dtype=float), np.asarray(y, dtype=float)
    if x.size < 2:
        return math.nan
    return float(np.polyfit(np.log(x), np.log(y), 1)[0])


def _timing(fn: Callable[[], object], cfg: BenchConfig) -> dict[str, float]:
    cpu: list[float] = []
    faults: list[int] = []

    def call() -> None:
        flt = resource.getrusage(resource.RUSAGE_SELF).ru_minflt
        start = time.process_time()
        fn()
        cpu.append(time.process_time() - start)
        faults.append(resource.getrusage(resource.RUSAGE_SELF).ru_minflt - flt)

    start = time.perf_counter()
    call()
    first = time.perf_counter() - start
    repeat = cfg.repeat
    if first * cfg.repeat > cfg.budget:
        repeat = max(min(cfg.min_repeat, cfg.repeat), int(cfg.budget / first))
    t = time_call(call, repeat=repeat, warmup=max(cfg.warmup - 1, 0))
    return {"median": t.median, "min": t.min, "max": t.max,
            "cpu_median": float(np.median(cpu[-repeat:])),
            "page_faults": float(np.median(faults[-repeat:])), "repeat": t.repeat}


def _stats(prefix: str, timing: dict[str, float]) -> dict[str, float]:
    return {f"{prefix}_{k}" if k in ("repeat", "page_faults") else f"{prefix}_s_{k}": v
            for k, v in timing.items()}


def _demo(cfg: BenchConfig, n_samples: int | None = None, m: int = 2) -> Any:
    n = cfg.base_samples if n_samples is None else n_samples
    return rotating_stiffness(
        n_samples=n, dt=cfg.duration / (n - 1), eigenvalues=np.linspace(400.0, 100.0, m)
    )


def _policy(method: str) -> Any:
    return make_policy(method, Settings.default(), random_state=0)


def default_methods(cfg: BenchConfig) -> list[str]:
    """Every registered method, ``gmr`` with each of ``cfg.states``.

    :func:`evaluation.settings.registered_methods`: the GMM/GMR, the four
    DMPs, then the other registered methods.
    """
    return registered_methods(cfg.states)


def _scaling_methods(specs: Sequence[str], cfg: BenchConfig) -> list[str]:
    """Each method once: the ``gmr`` family at ``cfg.scaling_states`` states."""
    picked = [f"gmr-{cfg.scaling_states}" if registry.parse_spec(s)[0] == "gmr" else s
              for s in specs]
    return list(dict.fromkeys(picked))


def _learn_reproduce(method: str, demo: Any, cfg: BenchConfig) -> dict[str, float]:
    fitted = _policy(method).fit(demo)
    return {
        **_stats("learning", _timing(lambda: _policy(method).fit(demo), cfg)),
        **_stats("reproduction", _timing(fitted.reproduce, cfg)),
    }


def _methods_table(
    specs: Sequence[str], cfg: BenchConfig, say: Callable[[str], None]
) -> pd.DataFrame:
    demo = _demo(cfg)
    rows = []
    for method in specs:
        say(f"methods: {method}")
        rows.append(_method_row(method, demo, cfg))
    return _method_frame(rows)


def _method_row(method: str, demo: Any, cfg: BenchConfig) -> dict[str, Any]:
    """One timed row: the method, its model and size, learning and reproduction.

    ``status`` is ``"ok"``, or the error the method raised on this case
    (whose times are then missing).
    """
    name, params = registry.parse_spec(method)
    row = {"method": method, "model": registry.label(name), "n_states": params.get("n_states"),
           "T": demo.n_samples, "m": demo.dim, "status": "ok"}
    try:
        row.update(_learn_reproduce(method, demo, cfg))
    except Exception as exc:  # noqa: BLE001 - a method's failure is a result, not a crash
        row["status"] = f"failed: {type(exc).__name__}: {exc}"
    return row


def _method_frame(rows: list[dict[str, Any]]) -> pd.DataFrame:
    df = pd.DataFrame(rows)
    df["n_states"] = df["n_states"].astype("Int64")
    return df


def _scaling(
    specs: Sequence[str], cfg: BenchConfig, variable: str, say: Callable[[str], None]
) -> pd.DataFrame:
    values = cfg.samples if variable == "T" else cfg.sizes
    rows = []
    for value in values:
        demo = _demo(cfg, n_samples=value) if variable == "T" else _demo(cfg, m=value)
        for method in _scaling_methods(specs, cfg):
            say(f"scaling in {variable}: {method}, {variable} = {value}")
            rows.append(_method_row(method, demo, cfg))
    return _method_frame(rows)


def _batch_goals(b: int) -> np.ndarray:
    return manifold.random_spd(2, b, rng=0, cond=4.0, scale=100.0)


_BATCH_COLUMNS = ["method", "B", "batched", "T", "m", "reproduction_s_median",
                  "reproduction_s_min", "reproduction_s_max", "reproduction_s_cpu_median",
                  "reproduction_page_faults", "reproduction_repeat", "reproduction_s_per_goal"]


def _scaling_batch(
    specs: Sequence[str], cfg: BenchConfig, say: Callable[[str], None]
) -> pd.DataFrame:
    """SPD-DMP reproducing B goals at once (empty without ``"spd-dmp"`` in ``specs``)."""
    if "spd-dmp" not in specs:
        return pd.DataFrame(columns=_BATCH_COLUMNS).astype({"batched": bool})
    demo = _demo(cfg)
    dmp = _policy("spd-dmp").fit(demo)
    rows = []
    # A single goal of shape (m, m) beside the batch of one, shape (1, m, m).
    cases = [(1, False)] + [(b, True) for b in cfg.batches]
    for b, batched in cases:
        say(f"scaling in B: B = {b}{'' if batched else ', one (m, m) goal'}")
        goals = _batch_goals(b) if batched else _batch_goals(1)[0]
        t = _timing(lambda: dmp.reproduce(goal=goals), cfg)
        rows.append({"method": "spd-dmp", "B": b, "batched": batched, "T": demo.n_samples,
                     "m": demo.dim, **_stats("reproduction", t),
                     "reproduction_s_per_goal": t["median"] / b})
    return pd.DataFrame(rows)


def _slopes(scaling_t: pd.DataFrame, scaling_b: pd.DataFrame) -> pd.DataFrame:
    rows = []
    for method, df in scaling_t.groupby("method", sort=False):
        df = df.sort_values("T")
        for op in ("learning", "reproduction"):
            rows.append(_slope_row(method, op, "T", df))
    df = scaling_b[scaling_b["batched"]].sort_values("B")
    if len(df):
        rows.append(_slope_row("spd-dmp", "reproduction", "B", df))
    return pd.DataFrame(rows)


def _slope_row(method: str, op: str, variable: str, df: pd.DataFrame) -> dict[str, Any]:
    if "status" in df:
        df = df[df["status"] == "ok"]
    x = df[variable].to_numpy()
    y, cpu = df[f"{op}_s_median"].to_numpy(), df[f"{op}_s_cpu_median"].to_numpy()
    return {"method": method, "operation": op, "variable": variable,
            "sizes": " ".join(map(str, x)), "slope": loglog_slope(x, y),
            "slope_two_largest": loglog_slope(x[-2:], y[-2:]),
            "slope_two_largest_cpu": loglog_slope(x[-2:], cpu[-2:])}


def _env_table(cfg: BenchConfig, say: Callable[[str], None]) -> pd.DataFrame:
    demo = _demo(cfg, n_samples=max(cfg.env_steps, 3))
    actions = demo.X[: cfg.env_steps]
    cases = {
        "raw 2-DoF": MassSpringDamperEnv(horizon=cfg.env_steps),
        "gym.make 2-DoF": gym.make(ENV_ID, horizon=cfg.env_steps,
                                   max_episode_steps=cfg.env_steps),
    }
    rows = []
    for name, env in cases.items():
        say(f"environment: {name}")
        t = time_steps(env, actions, repeats=cfg.repeat, warmup=max(cfg.warmup, 1))
        rows.append({"case": name, "steps_per_episode": len(actions),
                     "step_s_median": t.median, "step_s_min": t.min, "step_s_max": t.max,
                     "step_repeat": t.repeat})
        env.close()
    return pd.DataFrame(rows)


def _vector_env_table(cfg: BenchConfig, say: Callable[[str], None]) -> pd.DataFrame:
    rows = []
    for n in cfg.vector_envs:
        say(f"vectorized environment: N = {n}")
        rates = steps_per_second(n, steps=cfg.vector_steps, repeat=cfg.repeat)
        rows.append({"num_envs": n, "vector_steps_per_s": rates["vector_entry_point"],
                     "sync_steps_per_s": rates["sync"],
                     "speedup": rates["vector_entry_point"] / rates["sync"]})
    return pd.DataFrame(rows)


# --------------------------------------------------------------------------- memory


def _memory_case(case: str, size: int, cfg: BenchConfig) -> Callable[[], object]:
    """Set up a case (untimed) and return the call to measure."""
    if case == "spd-dmp batch":
        dmp = _policy("spd-dmp").fit(_demo(cfg))
        goals = _batch_goals(size)
        return lambda: dmp.reproduce(goal=goals)
    demo = _demo(cfg, n_samples=size)
    method = case.split()[0]
    if case.endswith("fit"):
        return lambda: _policy(method).fit(demo)
    fitted = _policy(method).fit(demo)
    return fitted.reproduce


def peak_rss_kib() -> tuple[int, str]:
    """Peak resident set size of this process in KiB, and where it was read.

    ``VmHWM`` of ``/proc/self/status`` (Linux) where available: the high-water
    mark of this address space. Else ``resource.getrusage(RUSAGE_SELF).ru_maxrss``
    (KiB on Linux, bytes on macOS), which on Linux survives ``exec`` and so also
    holds the parent's peak at the time of the ``fork``.
    """
    try:
        with open("/proc/self/status") as fh:
            for line in fh:
                if line.startswith("VmHWM:"):
                    return int(line.split()[1]), "VmHWM"
    except OSError:
        pass
    rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    return (rss // 1024 if sys.platform == "darwin" else rss), "ru_maxrss"


def _memory_child(argv: Sequence[str]) -> None:
    """Child process of :func:`_memory_table`: measure one case, print JSON."""
    import tracemalloc

    spec = json.loads(argv[0])
    cfg = BenchConfig(**{k: tuple(v) if isinstance(v, list) else v
                         for k, v in spec["config"].items()})
    fn = _memory_case(spec["case"], spec["size"], cfg)
    before, _ = peak_rss_kib()
    fn()
    after, source = peak_rss_kib()
    tracemalloc.start()
    fn()
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    print(json.dumps({"rss_before_kib": before, "rss_after_kib": after, "source": source,
                      "traced_peak": peak}))


def _memory_table(
    specs: Sequence[str], cfg: BenchConfig, say: Callable[[str], None]
) -> pd.DataFrame:
    """The largest cases of SPD-DMP and GMR among ``specs``, each in a child process."""
    gmr = f"gmr-{cfg.scaling_states}"
    t_max = max(cfg.samples)
    cases = []
    if "spd-dmp" in specs:
        cases.append(("spd-dmp batch", max(cfg.batches),
                      f"SPD-DMP reproduction, {max(cfg.batches)} goals x {cfg.base_samples} "
                      "steps, 2x2"))
    if gmr in _scaling_methods(specs, cfg):
        cases += [
            (f"{gmr} fit", t_max, f"GMR {cfg.scaling_states} states fit, T = {t_max}, 2x2"),
            (f"{gmr} reproduce", t_max,
             f"GMR {cfg.scaling_states} states prediction, T = {t_max}, 2x2"),
        ]
    root = str(Path(__file__).resolve().parents[2])
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join([root] + [p for p in [env.get("PYTHONPATH")] if p])
    code = ("import sys; from evaluation.bench.study import _memory_child; "
            "_memory_child(sys.argv[1:])")
    rows = []
    for case, size, description in cases:
        say(f"memory: {description}")
        spec = json.dumps({"case": case, "size": size, "config": asdict(cfg)})
        proc = subprocess.run([sys.executable, "-c", code, spec], capture_output=True,
                              text=True, env=env, check=False)
        if proc.returncode != 0:
            raise RuntimeError(f"memory measurement of {case!r} failed:\n{proc.stderr}")
        res = json.loads(proc.stdout.strip().splitlines()[-1])
        rows.append({
            "case": description,
            "peak_rss_mib": res["rss_after_kib"] / 1024,
            "rss_before_case_mib": res["rss_before_kib"] / 1024,
            "rss_growth_mib": (res["rss_after_kib"] - res["rss_before_kib"]) / 1024,
            "tracemalloc_peak_mib": res["traced_peak"] / 2**20,
            "rss_source": res["source"],
        })
    columns = ["case", "peak_rss_mib", "rss_before_case_mib", "rss_growth_mib",
               "tracemalloc_peak_mib", "rss_source"]
    return pd.DataFrame(rows, columns=columns)


# --------------------------------------------------------------------------- summaries


def _targets(tables: dict[str, pd.DataFrame], cfg: BenchConfig) -> pd.DataFrame:
    """The speed targets beside the measured medians; ``case`` says what was measured.

    A target whose method was not run (``--methods`` without it) has no
    measurement: ``measured`` is NaN and ``met`` is missing.
    """
    meth = tables["bench_methods"].set_index("method")
    scaling_b = tables["bench_scaling_B"]
    batch = scaling_b[scaling_b["batched"]].set_index("B")
    env = tables["bench_env"].set_index("case")
    vector = tables["bench_vector_env"].set_index("num_envs")
    n_vec = 256
    sds = tables.get("bench_sds_rm", pd.DataFrame({"method": []})).set_index("method")
    gmr = "gmr-10" if "gmr-10" in meth.index else f"gmr-{max(cfg.states)}"
    b = 1000 if 1000 in batch.index else (int(batch.index.max()) if len(batch) else 1000)
    t, steps = cfg.base_samples, cfg.env_steps

    def at(frame: pd.DataFrame, key: Any, column: str) -> float:
        return float(frame.loc[key, column]) if key in frame.index else math.nan

    measured = {
        "SPD-DMP fit, 400 samples 2x2":
            (f"spd-dmp fit, T={t}, m=2", at(meth, "spd-dmp", "learning_s_median")),
        "SPD-DMP reproduction, 400 steps":
            (f"spd-dmp reproduce, T={t}", at(meth, "spd-dmp", "reproduction_s_median")),
        "SPD-DMP reproduction, 1000 goals x 400 steps":
            (f"spd-dmp reproduce, B={b}, T={t}", at(batch, b, "reproduction_s_median")),
        "GMR 10 states fit": (f"{gmr} fit, T={t}", at(meth, gmr, "learning_s_median")),
        "GMR 10 states prediction, 400 steps":
            (f"{gmr} reproduce, T={t}", at(meth, gmr, "reproduction_s_median")),
        "environment step (raw 2-DoF)":
            (f"raw 2-DoF, {steps}-step episodes", at(env, "raw 2-DoF", "step_s_median")),
        "vectorized environment, 256 envs, steps/s over sync":
            (f"vector_entry_point / sync, N={n_vec}", at(vector, n_vec, "speedup")),
        "SDS-RM fit, 4 x 1000 samples 2x2":
            ("sds-rm fit, 4 x 1000 samples, m=2", at(sds, "sds-rm", "fit_s_median")),
        "SDS-RM rollout, 1000 steps":
            ("sds-rm reproduce, 1000 steps", at(sds, "sds-rm", "reproduce_s_median")),
    }
    for spec, name in (("euclidean-dmp", "Euclidean DMP"), ("cholesky-dmp", "Cholesky DMP"),
                       ("log-euclidean-dmp", "Log-Euclidean DMP")):
        measured[f"{name} fit, 400 samples 2x2"] = (
            f"{spec} fit, T={t}, m=2", at(meth, spec, "learning_s_median"))
        measured[f"{name} reproduction, 400 steps"] = (
            f"{spec} reproduce, T={t}", at(meth, spec, "reproduction_s_median"))
    rows = []
    for name, (limit, unit) in TARGETS.items():
        case, value = measured[name]
        if math.isnan(value) and name.startswith("vectorized environment"):
            case = f"not run: N={n_vec} is not among the sizes measured (--quick)"
        elif math.isnan(value):
            case = f"not run: {case.split(',')[0].split()[0]} is not among the methods"
        met = value >= limit if unit in AT_LEAST_UNITS else value <= limit
        rows.append({"target": name, "case": case, "measured": value, "limit": limit,
                     "unit": unit, "met": pd.NA if math.isnan(value) else met})
    slopes = tables["bench_slopes"]
    for r in slopes[slopes["variable"] == "T"].itertuples() if len(slopes) else ():
        largest = r.sizes.split()[-2:]
        if len(largest) < 2:
            continue
        rows.append({"target": f"linear growth in T, log-log slope <= {MAX_SLOPE}",
                     "case": f"{r.method} {r.operation}, T={largest[0]}..{largest[1]}",
                     "measured": r.slope_two_largest, "limit": MAX_SLOPE, "unit": "slope",
                     "met": bool(r.slope_two_largest <= MAX_SLOPE)})
    out = pd.DataFrame(rows)
    out["met"] = out["met"].astype("boolean")
    return out


def machine_table() -> pd.DataFrame:
    """The machine as a two-column table (``item``, ``value``)."""
    info = machine_info()
    versions = package_versions(("numpy", "scipy", "pandas", "threadpoolctl"))
    rows = [
        ("cpu_model", info["cpu_model"]),
        ("logical_cpus", info["logical_cpus"]),
        ("usable_cpus", info["usable_cpus"]),
        ("platform", info["platform"]),
        ("python", versions["python"]),
        ("numpy", versions["numpy"]),
        ("scipy", versions["scipy"]),
    ]
    try:
        config = np.show_config(mode="dicts")
        deps = config.get("Build Dependencies", {})
        for key in ("blas", "lapack"):
            d = deps.get(key, {})
            rows.append((f"numpy_build_{key}", f"{d.get('name')} {d.get('version', '')}".strip()))
    except (TypeError, AttributeError):  # numpy < 1.26 has no mode="dicts"
        pass
    for lib in info["blas"]:
        rows.append((f"threadpool_{lib['user_api']}",
                     f"{lib['internal_api']} {lib['version']}, {lib['num_threads']} threads"
                     + (f", {lib['architecture']}" if lib.get("architecture") else "")))
    if not info["blas"]:
        rows.append(("threadpool", "threadpoolctl not installed"))
    if hasattr(os, "getloadavg"):
        rows.append(("load_average_1_5_15_min", " ".join(f"{x:.2f}" for x in os.getloadavg())))
    rows.append(("measured_utc", _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds")))
    return pd.DataFrame(rows, columns=["item", "value"]).astype({"value": str})


NOTES: dict[str, str] = {
    "bench_methods": "Seconds per call, median, min and max over repeats after warm-up "
    "(evaluation.timing.time_call), one call at a time; the paper's demonstration. "
    "*_s_cpu_median: process CPU time per call (all threads): about twice the wall time "
    "when a second thread (an OpenBLAS worker) is busy or spinning. *_page_faults: minor "
    "page faults per call (median; fresh memory mapped by large temporaries).",
    "bench_table_one": "The paper's Table I (MATLAB, i9-8950HK) beside our medians; "
    "speedup_vs_paper = paper time / ours (> 1: faster than the paper); *_vs_spd_dmp = time "
    "/ SPD-DMP's time.",
    "bench_scaling_T": "Number of samples T over the same 3.99 s movement (finer grid).",
    "bench_scaling_m": "Matrix size m: the rotating stiffness with m eigenvalues "
    "from 400 to 100 N/m.",
    "bench_scaling_B": "SPD-DMP reproduction of a batch of B goals, shape (B, m, m), "
    "integrated together; batched = False: one goal of shape (m, m).",
    "bench_slopes": "Least-squares slopes of log median time against log size (all points, "
    "and between the two largest sizes, less biased by fixed per-call costs; _cpu: of the "
    "process CPU time, less sensitive to other processes' load).",
    "bench_env": "Seconds per step of spd_envs MassSpringDamper, one episode per repeat "
    "(evaluation.bench.env.time_steps), reset excluded.",
    "bench_vector_env": "Sub-environment steps per second of gym.make_vec(..., "
    "vectorization_mode='vector_entry_point') against 'sync' at N environments, medians of "
    "interleaved repeats (evaluation.bench.vector_env.steps_per_second).",
    "bench_memory": "Each case in a fresh child process. peak_rss: the child's peak resident "
    "set size after the case (VmHWM of /proc/self/status, else getrusage ru_maxrss; includes "
    "the interpreter and imports); rss_before_case: the same after set-up; tracemalloc_peak: "
    "peak of the allocations traced by tracemalloc during a second, traced run of the case.",
    "bench_sds_rm": "SDS-RM (defaults) at the size of an R-LASA shape: 4 synthetic "
    "demonstrations of 1000 samples of 2x2 (evaluation.bench.sds_rm); seconds, medians; "
    "act_1000: reset + 1000 online act calls.",
    "bench_targets": "Speed targets (medians, 2-core machine); met is empty for a target "
    "whose method was not run.",
    "bench_machine": "Load average: other processes running meanwhile slow every figure.",
}


# --------------------------------------------------------------------------- outputs


def figure_scaling(tables: dict[str, pd.DataFrame]) -> Any:
    """Log-log figure: time against T (each method) and against B (SPD-DMP)."""
    figure_cls = require_matplotlib()
    fig = figure_cls(figsize=(10, 4), layout="constrained")
    ax_t, ax_b = fig.subplots(1, 2)
    slopes = tables["bench_slopes"].set_index(["method", "operation", "variable"])
    scaling_t = tables["bench_scaling_T"]
    scaling_t = scaling_t[scaling_t["status"] == "ok"]
    for method, df in scaling_t.groupby("method", sort=False):
        df = df.sort_values("T")
        for op, style in (("learning", "o-"), ("reproduction", "s--")):
            p, q = slopes.loc[(method, op, "T"), ["slope", "slope_two_largest"]]
            ax_t.loglog(df["T"], df[f"{op}_s_median"], style,
                        label=f"{method} {op} (slope {p:.2f}; two largest {q:.2f})")
            ax_t.fill_between(df["T"], df[f"{op}_s_min"], df[f"{op}_s_max"], alpha=0.2)
    t = scaling_t
    x = np.array([t["T"].min(), t["T"].max()], dtype=float)
    y0 = float(t.loc[t["T"] == x[0], "learning_s_median"].min())
    ax_t.loglog(x, y0 * x / x[0], ":", color="0.5", label="slope 1 (reference)")
    ax_t.set(xlabel="samples T", ylabel="seconds per call (median)", title="time vs T")
    df = tables["bench_scaling_B"]
    df = df[df["batched"]].sort_values("B")
    if len(df):
        p = slopes.loc[("spd-dmp", "reproduction", "B"), "slope"]
        ax_b.loglog(df["B"], df["reproduction_s_median"], "o-",
                    label=f"spd-dmp reproduction (slope {p:.2f})")
        ax_b.fill_between(df["B"], df["reproduction_s_min"], df["reproduction_s_max"],
                          alpha=0.2)
        single = tables["bench_scaling_B"]
        single = single[~single["batched"]]
        ax_b.loglog(single["B"], single["reproduction_s_median"], "*", markersize=12,
                    label="spd-dmp, one (m, m) goal (unbatched)")
        ax_b.set(title=f"time vs B ({int(df['T'].iloc[0])} steps)")
    else:
        ax_b.text(0.5, 0.5, "spd-dmp not among the methods", ha="center", va="center",
                  transform=ax_b.transAxes)
    ax_b.set(xlabel="goals B", ylabel="seconds per call (median)")
    for ax in (ax_t, ax_b):
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=8)
    return fig


def report_text(tables: dict[str, pd.DataFrame], title: str = "spd-eval bench") -> str:
    """All tables as one Markdown document, each headed by its note."""
    parts = [f"# {title}\n"]
    for name, df in tables.items():
        parts.append(f"## {name}\n\n{NOTES.get(name, '')}\n\n{format_table(df)}\n")
    return "\n".join(parts)


def _write(tables: dict[str, pd.DataFrame], out: str | os.PathLike, cfg: BenchConfig,
           quick: bool, specs: Sequence[str], seconds: float) -> list[str]:
    output = OutputFolder(out)
    with output as folder:
        written, problems = write_tables(tables, folder, ["csv", "markdown"], NOTES)
        files = [p.name for p in written]
        (folder / "bench.md").write_text(report_text(tables))
        files.append("bench.md")
        try:
            fig = figure_scaling(tables)
            fig.savefig(folder / "bench_scaling.png", dpi=120)
            files.append("bench_scaling.png")
        except MissingExtraError as exc:
            problems.append(str(exc))
        for msg in problems:
            sys.stderr.write(f"spd-eval bench: {msg}\n")
        write_manifest(folder / MANIFEST, command="spd-eval bench", quick=quick,
                       config=asdict(cfg), methods=list(specs), notes=NOTES,
                       files=sorted(files),
                       missing_extras=problems, total_s=seconds)
    return files


def run_bench(
    *,
    methods: Sequence[str] | None = None,
    quick: bool = False,
    out: str | os.PathLike | None = None,
    config: BenchConfig | None = None,
    progress: Callable[[str], None] | None = None,
) -> dict[str, pd.DataFrame]:
    """Run the benchmark; return its tables and, with ``out``, write them.

    Parameters
    ----------
    methods : sequence of str, optional
        Method specs (:func:`methods.parse_spec`); :func:`default_methods` if
        not given: every registered method.
    quick : bool
        Few repeats and small sizes (:meth:`BenchConfig.quick`), a few seconds.
    out : path, optional
        Output folder, written atomically (:class:`evaluation.report.OutputFolder`):
        each table as CSV and Markdown, ``bench.md`` with all of them,
        ``bench_scaling.png`` (needs matplotlib) and ``run.json``.
    config : BenchConfig, optional
        Overrides ``quick``.
    progress : callable, optional
        Called with a short message before each case.

    Returns
    -------
    dict of str to pandas.DataFrame
        ``bench_targets``, ``bench_methods``, ``bench_table_one``,
        ``bench_scaling_T``, ``bench_scaling_m``, ``bench_scaling_B``,
        ``bench_slopes``, ``bench_env``, ``bench_vector_env``, ``bench_memory``,
        ``bench_sds_rm`` (when an ``sds-rm`` spec is among the methods), ``bench_machine``.
    """
    cfg = config or (BenchConfig.quick() if quick else BenchConfig())
    specs = check_methods(methods, default_methods(cfg))
    say = progress or (lambda _msg: None)
    if out is not None:
        check_output_folder(out)  # fail before the work, not after
    started = time.perf_counter()
    machine_before = machine_table()
    tables: dict[str, pd.DataFrame] = {}
    tables["bench_methods"] = _methods_table(specs, cfg, say)
    tables["bench_table_one"] = table_one(tables["bench_methods"])
    tables["bench_scaling_T"] = _scaling(specs, cfg, "T", say)
    tables["bench_scaling_m"] = _scaling(specs, cfg, "m", say)
    tables["bench_scaling_B"] = _scaling_batch(specs, cfg, say)
    tables["bench_slopes"] = _slopes(tables["bench_scaling_T"], tables["bench_scaling_B"])
    tables["bench_env"] = _env_table(cfg, say)
    tables["bench_vector_env"] = _vector_env_table(cfg, say)
    tables["bench_memory"] = _memory_table(specs, cfg, say)
    if "sds-rm" in {registry.parse_spec(s)[0] for s in specs}:
        say("sds-rm: 4 x 1000 samples")
        tables["bench_sds_rm"] = bench_sds_rm(repeat=max(cfg.min_repeat, cfg.repeat // 3))
    machine = machine_table()
    load = machine_before["item"] == "load_average_1_5_15_min"
    if load.any():
        extra = machine_before[load].assign(item="load_average_at_start")
        machine = pd.concat([machine, extra], ignore_index=True)
    tables = {"bench_targets": _targets(tables, cfg), **tables, "bench_machine": machine}
    if out is not None:
        _write(tables, out, cfg, quick, specs, time.perf_counter() - started)
    return tables


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of ``spd-eval bench``."""
    parser = argparse.ArgumentParser(
        prog="spd-eval bench",
        description="Time every registered method (SPD-DMP, the Riemannian GMM/GMR, ...), "
        "their scaling in T, m and B, the environment step and the peak memory; print the "
        "tables and, with --out, write CSV, Markdown, a log-log figure and run.json.",
    )
    parser.add_argument("--methods", nargs="+", metavar="SPEC",
                        help="method specs to time (default: every registered method, gmr "
                        "with 1 4 7 10 states; with --quick 1 4)")
    parser.add_argument("--quick", action="store_true",
                        help="two repeats and small sizes: a few seconds, for tests")
    parser.add_argument("--out", metavar="DIR", default=None,
                        help=f"output folder (e.g. {DEFAULT_OUT}); tables are only printed "
                        "without it")
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``spd-eval bench``; returns the exit code (2 on a usage error)."""
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
        if args.out is not None:
            try:
                check_output_folder(args.out)
            except ValueError as exc:
                parser.error(str(exc))
        if args.methods is not None:
            try:
                check_methods(args.methods, ())
            except ValueError as exc:
                parser.error(f"--methods: {exc}")
    except SystemExit as exc:
        return int(exc.code or 0)

    def progress(msg: str) -> None:
        sys.stderr.write(f"spd-eval bench: {msg}\n")

    tables = run_bench(methods=args.methods, quick=args.quick, out=args.out, progress=progress)
    sys.stdout.write(report_text(tables))
    if args.out is not None:
        sys.stdout.write(f"\nWrote the tables to {Path(args.out).absolute()}\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
