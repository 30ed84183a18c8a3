"""The ``lasa`` experiment: the four DMPs and Riemannian GMR on skills from human drawings.

For each LASA shape and each kind of SPD trajectory of
:mod:`evaluation.datasets.lasa` (manipulability ellipsoids of a planar arm
drawing each of the 7 demonstrations; variability stiffness, as 7 jackknife
replicates), the methods below are fitted and their reproductions compared
with the demonstrations sample by sample (Log-Euclidean distance, JBLD
divergence):

The compared methods are method specs of the registry (``methods=``;
default :meth:`evaluation.settings.Settings.default_methods`: ``spd-dmp``,
``euclidean-dmp``, ``cholesky-dmp``, ``log-euclidean-dmp``, ``gmr-4``,
``gmr-7``, ``gmr-10``). A method whose ``reproduce`` takes a ``goal`` or a
``start`` (the DMPs, SDS-RM, the start-conditioned mean and the blends) gives
three rows:

``<spec>-single``
    fitted on one demonstration, reproducing it (split ``fit`` only: one
    fit per demonstration).
``<spec>-all``
    fitted on all demonstrations, reproduced from its own start and goal
    (for SPD-DMP the Fréchet means of the demonstrations' first and last
    samples, for a baseline DMP the matrices of the mean coordinates).
``<spec>-all-adapt``
    the same fit, reproduced with the goal (and, where ``reproduce`` takes
    ``start``, the start) of the demonstration it is compared with: the
    task parameters, known at run time.

A method with neither input (such as GMR)
gives one row, ``<spec>``: fitted on all demonstrations. Last comes

``pointwise-mean``
    a reference, not a policy: at each sample the Log-Euclidean mean
    :math:`\\exp(\\frac1N \\sum_k \\log X_{k,l})` of the training
    demonstrations. Its error is the part due to the spread of the human
    demonstrations, which no model of their mean removes; a method's error
    above it is the model's own.

Split ``fit``: fitted on all the selected demonstrations, compared with each
of them. Split ``loo`` (leave one demonstration out): for each selected
demonstration, fitted on the others and compared with the one left out, so
the table measures generalization, not only fitting. Timings (learning on
all demonstrations, reproduction on the T-sample grid) are medians of
:func:`evaluation.timing.time_call`, measured in this process one call at a
time, on the first ``timing_shapes`` shapes.
"""

from __future__ import annotations

import inspect
import time
import warnings
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np
import pandas as pd

from evaluation.datasets import lasa as lasa_data
from evaluation.experiments.lasa.cli import DEFAULT_FIGURE_SHAPES, default_methods
from evaluation.harness import check_methods, make_policy
from evaluation.metrics import error_table
from evaluation.parallel import Trial, run_trials, trial_seed_sequence
from evaluation.registry import ExperimentResult
from evaluation.settings import Settings
from evaluation.timing import time_call
from spd_envs import Demonstration, manifold
from spd_envs._validation import distinct_choices

__all__ = [
    "DEFAULT_FIGURE_SHAPES",
    "DEFAULT_METHODS",
    "METRICS",
    "REFERENCE",
    "lasa",
    "method_names",
    "row_method",
    "run_lasa",
]

#: :func:`default_methods` under the default settings (GMR with 4, 7, 10 states).
DEFAULT_METHODS: tuple[str, ...] = tuple(default_methods(Settings.default()))
DEFAULT_SAMPLES = 100
STATISTICS = ("mean", "median", "max")
METRICS = {"log_euclidean": "log_euclidean_distance", "jbld": "jbld_divergence"}


#: The reference of the tables: the pointwise Log-Euclidean mean of the training demos.
REFERENCE = "pointwise-mean"
_SUFFIXES = {"single": "-single", "all": "-all", "adapt": "-all-adapt"}


def _plan(
    specs: Sequence[str], settings: Settings | None = None
) -> list[tuple[str, str, str]]:
    """``(row name, spec, variant)`` in table order; variant: single, all, adapt or own."""
    plan = []
    for spec in specs:
        if _task_inputs(make_policy(spec, settings or Settings())):
            plan += [(spec + suffix, spec, variant) for variant, suffix in _SUFFIXES.items()]
        else:
            plan.append((spec, spec, "own"))
    return plan


def method_names(
    methods: Sequence[str] = DEFAULT_METHODS, settings: Settings | None = None
) -> list[str]:
    """Row names of the compared methods, in table order, the reference last."""
    return [row for row, _, _ in _plan(methods, settings)] + [REFERENCE]


def row_method(row: str) -> tuple[str, str]:
    """``(spec, variant)`` of a row name of the tables (variant ``""`` for the reference).

    ``"spd-dmp-all-adapt"`` gives ``("spd-dmp", "adapt")``, ``"gmr-4"``
    ``("gmr-4", "own")``.
    """
    if row == REFERENCE:
        return row, ""
    for variant, suffix in sorted(_SUFFIXES.items(), key=lambda kv: -len(kv[1])):
        if row.endswith(suffix):
            return row[: -len(suffix)], variant
    return row, "own"


class _PointwiseMean:
    """The Log-Euclidean mean of the training demonstrations at each sample."""

    def fit(self, demos: Sequence[Demonstration]) -> _PointwiseMean:
        self.mean_ = manifold.expm(np.mean([manifold.logm(d.X) for d in demos], axis=0))
        return self

    def reproduce(self, t: np.ndarray) -> np.ndarray:
        return self.mean_


def _task_inputs(policy: Any) -> list[str]:
    """The task parameters a policy is reproduced with in the ``adapt`` rows.

    ``start`` if its ``reproduce`` takes one; ``goal`` if it takes one and the
    method has a goal to move (it switches goals, or it takes a start too: a
    start-driven model carried to a new goal); none for a method such as GMR,
    whose ``goal`` argument only refuses.
    """
    parameters = inspect.signature(policy.reproduce).parameters
    has_start = "start" in parameters
    inputs = ["start"] if has_start else []
    if "goal" in parameters and (policy.supports_goal_switching or has_start):
        inputs.append("goal")
    return inputs


def _reproduce(variant: str, policy: Any, target: Demonstration) -> np.ndarray:
    if variant != "adapt":
        return policy.reproduce(target.t)
    given = {"start": target.X[0], "goal": target.X[-1]}
    return policy.reproduce(target.t, **{name: given[name] for name in _task_inputs(policy)})


def _errors(target: Demonstration, estimate: np.ndarray) -> dict[str, np.ndarray]:
    per_time = error_table(target.X, estimate, tuple(METRICS), t=target.t).per_time
    return {m: per_time[col].to_numpy() for m, col in METRICS.items()}


def _turn_rate(positions: np.ndarray, t: np.ndarray) -> np.ndarray:
    """:math:`|d\\phi/dt|`, the heading's rate of change along a drawing, rad/s.

    Zero where the pen hardly moves, so that the heading of a resting pen
    does not count as a turn.
    """
    vel = np.gradient(positions, t, axis=0)
    speed = np.linalg.norm(vel, axis=1)
    acc = np.gradient(vel, t, axis=0)
    cross = vel[:, 0] * acc[:, 1] - vel[:, 1] * acc[:, 0]
    moving = speed > 1e-3 * speed.max()
    return np.where(moving, np.abs(cross) / np.where(moving, speed**2, 1.0), 0.0)


def _spd_speed(X: np.ndarray, t: np.ndarray) -> np.ndarray:
    """Affine-invariant speed :math:`d_{AI}(X_l, X_{l+1}) / \\delta t`, one per sample."""
    step = manifold.affine_invariant(X[:-1], X[1:]) / np.diff(t)
    return np.r_[step, step[-1]]


def _skill_demos(
    shape: str, kind: str, n_samples: int, arm: lasa_data.PlanarArm | None
) -> list[Demonstration]:
    extra = {"arm": arm} if kind == "manipulability" and arm is not None else {}
    return lasa_data.skill_demos(shape, kind, n_samples, **extra)


def _lasa_trial(
    ss: np.random.SeedSequence,
    *,
    shape: str,
    kind: str,
    demos: Sequence[int],
    n_samples: int,
    methods: Sequence[str],
    settings: Settings,
    arm: lasa_data.PlanarArm | None = None,
) -> dict[str, Any]:
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", lasa_data.NearSingularWarning)
        all_demos = _skill_demos(shape, kind, n_samples, arm)
    near_singular = [w for w in caught if issubclass(w.category, lasa_data.NearSingularWarning)]
    chosen = [all_demos[k] for k in demos]
    random_state = int(ss.generate_state(1, dtype=np.uint32)[0])
    rows: list[dict] = []
    curves: dict[tuple[str, str], list[dict[str, np.ndarray]]] = {}
    profiles: list[pd.DataFrame] = []
    convergence: list[dict] = []

    plan = _plan(methods, settings)
    singles = {row for row, _, variant in plan if variant == "single"}

    def fit(method: str, train: list[Demonstration], split: str, left_out: int | None) -> Any:
        spec, _ = row_method(method)
        with warnings.catch_warnings(record=True) as em_warnings:
            warnings.simplefilter("always")
            if method == REFERENCE:
                policy = _PointwiseMean().fit(train)
            else:
                policy = make_policy(spec, settings, random_state).fit(train)
        for w in em_warnings:
            warnings.warn_explicit(w.message, w.category, w.filename, w.lineno)
        if hasattr(policy, "converged_"):
            convergence.append({"shape": shape, "kind": kind, "method": method, "split": split,
                                "left_out": left_out, "n_iter": int(policy.n_iter_),
                                "converged": bool(policy.converged_)})
        return policy

    def record(method: str, split: str, target_index: int, estimate: np.ndarray) -> None:
        errs = _errors(chosen[target_index], estimate)
        curves.setdefault((method, split), []).append(errs)
        row = {"shape": shape, "kind": kind, "method": method, "split": split,
               "demo": demos[target_index]}
        for m, values in errs.items():
            for stat in STATISTICS:
                row[f"{METRICS[m]}_{stat}"] = float(getattr(np, stat)(values))
        rows.append(row)
        if target_index == 0 and (split == "loo" or method in singles):
            profiles.append(_profile(shape, kind, f"{method}/{split}", chosen[0], estimate))

    profiles.append(_profile(shape, kind, "demonstration", chosen[0], chosen[0].X))
    for row, spec, _ in plan:
        if row in singles:
            for i, demo in enumerate(chosen):
                policy = make_policy(spec, settings, random_state).fit(demo)
                record(row, "fit", i, _reproduce("single", policy, demo))
    together = [(row, spec, variant) for row, spec, variant in plan if row not in singles]
    together.append((REFERENCE, REFERENCE, "own"))
    fitted: dict[str, Any] = {}  # one fit per spec, shared by its -all and -all-adapt rows
    for row, spec, variant in together:
        if spec not in fitted:
            fitted[spec] = fit(row, chosen, "fit", None)
        for i, demo in enumerate(chosen):
            record(row, "fit", i, _reproduce(variant, fitted[spec], demo))
    if len(chosen) > 1:
        for i, demo in enumerate(chosen):
            others = [d for j, d in enumerate(chosen) if j != i]
            loo: dict[str, Any] = {}
            for row, spec, variant in together:
                if spec not in loo:
                    loo[spec] = fit(row, others, "loo", demos[i])
                record(row, "loo", i, _reproduce(variant, loo[spec], demo))

    t = chosen[0].t
    phase = (t - t[0]) / (t[-1] - t[0])
    positions = np.stack([d.positions for d in chosen])
    turn = np.mean([_turn_rate(p, t) for p in positions], axis=0)
    spd_speed = np.mean([_spd_speed(d.X, t) for d in chosen], axis=0)
    cond = np.mean([d.meta["condition_number"] for d in chosen], axis=0)
    per_time = []
    raw = {}
    for (method, split), items in curves.items():
        frame = {"shape": shape, "kind": kind, "method": method, "split": split,
                 "step": np.arange(t.size), "phase": phase}
        for m in METRICS:
            stacked = np.stack([e[m] for e in items])
            raw[(method, split, m)] = stacked.ravel()
            frame[METRICS[m]] = stacked.mean(axis=0)
        frame.update(turn_rate=turn, spd_speed=spd_speed, condition_number=cond)
        per_time.append(pd.DataFrame(frame))
    conditioning = lasa_data.conditioning(chosen)
    conditioning["warnings"] = len(near_singular)
    return {
        "rows": pd.DataFrame(rows),
        "per_time": pd.concat(per_time, ignore_index=True),
        "profiles": pd.concat(profiles, ignore_index=True),
        "conditioning": conditioning,
        "gmr_convergence": pd.DataFrame(convergence),
        "raw": raw,
    }


def _profile(
    shape: str, kind: str, source: str, demo: Demonstration, X: np.ndarray
) -> pd.DataFrame:
    return pd.DataFrame({
        "shape": shape, "kind": kind, "source": source, "step": np.arange(demo.n_samples),
        "time": demo.t, "position_0": demo.positions[:, 0], "position_1": demo.positions[:, 1],
        "x00": X[:, 0, 0], "x01": X[:, 0, 1], "x11": X[:, 1, 1],
    })


def _per_shape(rows: pd.DataFrame) -> pd.DataFrame:
    keys = ["kind", "split", "method", "shape"]
    agg = {}
    for col in METRICS.values():
        agg[f"{col}_mean"] = (f"{col}_mean", "mean")
        agg[f"{col}_median"] = (f"{col}_median", "median")
        agg[f"{col}_max"] = (f"{col}_max", "max")
    return rows.groupby(keys, sort=False).agg(**agg).reset_index()


def _aggregate(raw: list[dict], methods: Sequence[str], kinds: Sequence[str]) -> pd.DataFrame:
    """Statistics over every sample of every demonstration of every shape."""
    out = []
    for kind, by_kind in zip(kinds, raw):
        for (method, split) in dict.fromkeys((m, s) for m, s, _ in by_kind):
            row = {"kind": kind, "split": split, "method": method}
            for m, col in METRICS.items():
                values = by_kind[(method, split, m)]
                for stat in STATISTICS:
                    row[f"{col}_{stat}"] = float(getattr(np, stat)(values))
            out.append(row)
    frame = pd.DataFrame(out)
    order = {m: i for i, m in enumerate(methods)}
    frame["_order"] = frame["method"].map(order)
    frame = frame.sort_values(["kind", "split", "_order"], kind="stable").drop(columns="_order")
    return frame.reset_index(drop=True)


def _worst(per_shape: pd.DataFrame, per_time: pd.DataFrame) -> pd.DataFrame:
    """Where each method does worst, and what the drawing does there.

    For each kind, split and method: the shape with the largest mean
    Log-Euclidean error; the phase of its peak error; the heading turn rate,
    the SPD speed and the condition number there relative to their medians
    along that shape; and, over all shapes and samples, the Spearman rank
    correlation of the per-time error with each of them. For the
    multi-demonstration methods the same is given for the excess error over
    the pointwise mean (``excess_*``), the model's own part of the error.
    """
    col = METRICS["log_euclidean"]
    keys = ["kind", "split", "shape", "step"]
    reference = per_time[per_time["method"] == REFERENCE].set_index(keys)[col]
    rows = []
    for (kind, split, method), group in per_shape.groupby(["kind", "split", "method"], sort=False):
        if method == REFERENCE:
            continue
        worst = group.loc[group[f"{col}_mean"].idxmax()]
        curve = per_time[(per_time["kind"] == kind) & (per_time["split"] == split)
                         & (per_time["method"] == method)].copy()
        one = curve[curve["shape"] == worst["shape"]]
        peak = one.loc[one[col].idxmax()]
        row = {
            "kind": kind, "split": split, "method": method, "worst_shape": worst["shape"],
            f"{col}_mean": worst[f"{col}_mean"], "peak_phase": peak["phase"],
            f"peak_{col}": peak[col],
        }
        for feature in ("turn_rate", "spd_speed", "condition_number"):
            median = float(one[feature].median())
            row[f"peak_{feature}_vs_median"] = peak[feature] / median if median > 0 else np.nan
            row[f"spearman_{feature}"] = float(curve[col].rank().corr(curve[feature].rank()))
        if row_method(method)[1] != "single" and len(reference):
            ref = reference.reindex(pd.MultiIndex.from_frame(curve[keys])).to_numpy()
            curve["excess"] = curve[col].to_numpy() - ref
            by_shape = curve.groupby("shape")["excess"].mean()
            row["excess_worst_shape"] = by_shape.idxmax()
            row["excess_mean_worst_shape"] = float(by_shape.max())
            row["excess_mean_all"] = float(curve["excess"].mean())
            one = curve[curve["shape"] == by_shape.idxmax()]
            row["excess_peak_phase"] = float(one.loc[one["excess"].idxmax(), "phase"])
            for feature in ("turn_rate", "spd_speed", "condition_number"):
                row[f"excess_spearman_{feature}"] = float(
                    curve["excess"].rank().corr(curve[feature].rank())
                )
        rows.append(row)
    return pd.DataFrame(rows)


def _timings(
    shapes: Sequence[str], kinds: Sequence[str], demos: Sequence[int], n_samples: int,
    methods: Sequence[str], settings: Settings, seed: int, repeat: int,
    arm: lasa_data.PlanarArm | None,
) -> pd.DataFrame:
    rows = []
    for shape in shapes:
        for kind in kinds:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", lasa_data.NearSingularWarning)
                chosen = [_skill_demos(shape, kind, n_samples, arm)[k] for k in demos]
            ss = trial_seed_sequence(f"lasa/{shape}/{kind}", seed)
            random_state = int(ss.generate_state(1, dtype=np.uint32)[0])
            for row, spec, variant in _plan(methods, settings):
                train = chosen[0] if variant == "single" else chosen
                learn = time_call(lambda: make_policy(spec, settings, random_state).fit(train),
                                  repeat=repeat, warmup=1)
                policy = make_policy(spec, settings, random_state).fit(train)
                repro = time_call(lambda: _reproduce(variant, policy, chosen[0]),
                                  repeat=repeat, warmup=1)
                rows.append({"shape": shape, "kind": kind, "method": row,
                             "n_demos": 1 if variant == "single" else len(chosen),
                             "T": n_samples, **learn.as_dict("learning_s_"),
                             **repro.as_dict("reproduction_s_")})
    return pd.DataFrame(rows)


def run_lasa(
    shapes: Sequence[str] | None = None,
    kinds: Sequence[str] | None = None,
    demos: Sequence[int] | None = None,
    seed: int = 0,
    *,
    n_samples: int = DEFAULT_SAMPLES,
    methods: Sequence[str] | None = None,
    settings: Settings | None = None,
    arm: lasa_data.PlanarArm | None = None,
    timing: bool = True,
    timing_shapes: int = 3,
    timing_repeat: int = 3,
    n_jobs: int = 1,
    backend: str = "loky",
    scheduler: str | None = None,
    progress: Callable[[int, int], None] | None = None,
) -> ExperimentResult:
    """Fit the methods on LASA skills; errors and timings.

    Parameters
    ----------
    shapes : sequence of str, optional
        LASA shape names (all 30 by default).
    kinds : sequence of {"manipulability", "stiffness"}, optional
        Both by default.
    demos : sequence of int, optional
        Demonstrations (0-6) used, all 7 by default; leave-one-out needs 2.
    seed : int
        Seeds the GMM initialization of each (shape, kind) trial through
        :func:`evaluation.parallel.trial_seed_sequence` (only
        ``init="kmeans"`` draws from it; the default time-bin init does not).
    n_samples : int
        Samples T of each demonstration after resampling.
    methods : sequence of str, optional
        Method specs (:func:`methods.parse_spec`); by default
        :func:`default_methods` of ``settings`` (:data:`DEFAULT_METHODS` under
        the default settings).
    settings : Settings, optional
        Holds the methods' hyper-parameters (:meth:`Settings.params_of`).
    arm : evaluation.datasets.lasa.PlanarArm, optional
        The arm of the manipulability skills (the default arm if not given);
        e.g. ``PlanarArm(letter_origin=(0.0, 1.22))`` draws the letters near
        the edge of the workspace, where ellipsoids become near-singular.
    timing : bool
        Measure learning and reproduction times.
    timing_shapes, timing_repeat : int
        Timed shapes (the first ones selected) and repeats per call.
    n_jobs, backend, scheduler, progress
        As :func:`evaluation.parallel.run_trials` (one trial per shape and kind).

    Returns
    -------
    ExperimentResult
        ``tables``: ``lasa`` (one row per shape x kind x method x split x
        demonstration: mean, median and max over time of both errors),
        ``lasa_per_shape``, ``lasa_per_time`` (errors averaged over the
        demonstrations, with the turn rate, SPD speed and condition number of
        the demonstrations), ``lasa_profiles`` (demonstration 0 and its
        reproductions), ``lasa_conditioning``, ``lasa_timing``; ``summary``:
        ``lasa_summary`` (statistics over all samples of all shapes),
        ``lasa_worst`` (where each method does worst) and ``lasa_timing_summary``.
    """
    names = lasa_data.shape_names()
    shapes = distinct_choices(shapes, names, "shapes")
    kinds = distinct_choices(kinds, lasa_data.KINDS, "kinds")
    demos = distinct_choices(demos, list(range(lasa_data.N_DEMOS)), "demos")
    settings = settings or Settings.default()
    specs = check_methods(methods, default_methods(settings))
    trials = [
        Trial(f"lasa/{shape}/{kind}", seed, _lasa_trial,
              {"shape": shape, "kind": kind, "demos": demos, "n_samples": n_samples,
               "methods": specs, "settings": settings, "arm": arm})
        for kind in kinds for shape in shapes
    ]
    results = run_trials(trials, n_jobs=n_jobs, backend=backend, scheduler=scheduler,
                         progress=progress)
    out = ExperimentResult("lasa")
    for part in ("rows", "per_time", "profiles", "conditioning", "gmr_convergence"):
        name = "lasa" if part == "rows" else f"lasa_{part}"
        out.tables[name] = pd.concat([r[part] for r in results], ignore_index=True)
    out.tables["lasa_per_shape"] = _per_shape(out.tables["lasa"])
    raw_by_kind = []
    for kind in kinds:
        merged: dict = {}
        for trial, r in zip(trials, results):
            if trial.kwargs["kind"] == kind:
                for key, values in r["raw"].items():
                    merged.setdefault(key, []).append(values)
        raw_by_kind.append({k: np.concatenate(v) for k, v in merged.items()})
    out.summary["lasa_summary"] = _aggregate(raw_by_kind, method_names(specs, settings), kinds)
    out.summary["lasa_worst"] = _worst(out.tables["lasa_per_shape"], out.tables["lasa_per_time"])
    out.notes["lasa_summary"] = (
        f"{len(shapes)} shape(s), demonstrations {demos}, T = {n_samples}; statistics over "
        "every sample of every compared demonstration of every shape; jbld is the divergence "
        "(not its square root); split fit: trained on all, loo: trained without the "
        "demonstration compared"
    )
    out.notes["lasa_worst"] = (
        "worst shape by mean Log-Euclidean error; peak_*_vs_median: the feature at the "
        "peak error over its median along that shape; spearman_*: rank correlation of "
        "the per-time error with the feature over all shapes and samples"
    )
    if timing:
        tic = time.perf_counter()
        times = _timings(shapes[:timing_shapes], kinds, demos, n_samples, specs,
                         settings, seed, timing_repeat, arm)
        out.tables["lasa_timing"] = times
        summary = times.groupby(["kind", "method"], sort=False)[
            ["learning_s_median", "reproduction_s_median"]].median().reset_index()
        out.summary["lasa_timing_summary"] = summary
        out.notes["lasa_timing_summary"] = (
            f"seconds, median over {min(timing_shapes, len(shapes))} shape(s) of medians of "
            f"{timing_repeat} repeats after 1 warm-up, one call at a time "
            f"({time.perf_counter() - tic:.1f} s to measure)"
        )
    return out


def lasa(
    settings: Settings | None = None,
    *,
    methods: Sequence[str] | None = None,
    seeds: Sequence[int] = (0,),
    shapes: Sequence[str] | None = None,
    kinds: Sequence[str] | None = None,
    demos: Sequence[int] | None = None,
    **kwargs: Any,
) -> ExperimentResult:
    """:func:`run_lasa` called as :func:`evaluation.registry.run_experiment` calls.

    The data and the default methods are deterministic, so only the first
    seed is used.
    """
    return run_lasa(shapes, kinds, demos, seed=int(list(seeds)[0]), methods=methods,
                    settings=settings, **kwargs)
