"""The ``rlasa`` experiment: every method on R-LASA SPD, the published results beside ours.

One model per shape and method, learned from the shape's 4 demonstrations
(:func:`evaluation.experiments.rlasa.dataset.load`), is reproduced from each
demonstration's first sample and scored by the protocols of
:mod:`evaluation.experiments.rlasa.protocols`:

``riemannianflow``
    mean and max Log-Euclidean error after the monotone pairing, all 30
    shapes, beside RiemannianFlow's published per-shape errors;
``sdsrm``
    SDS-RM's RMSE (LASA units) on every 10th sample, convergence at 10 % and
    5 % of the initial distance, training time per shape; first 26 shapes;
``held-out``
    one model per demonstration left out, learned from the other 3,
    reproduced from the left-out start and scored against it with
    RiemannianFlow's measure (SDS-RM's RMSE is recorded too).

How a method is rolled out (:func:`rollout`):

- time-driven (the default): ``policy.reproduce(t, start=X_0)`` on the
  demonstration's 1,000-sample grid, ``start`` passed only if ``reproduce``
  takes it (Riemannian GMR does not: it has no start input, so its 4
  reproductions of a shape are the same);
- state-driven, a :class:`~methods.Policy` whose class attribute
  :attr:`~methods.Policy.autonomous` is True (an autonomous dynamical system, whose
  ``reproduce(t, start=X_0)`` integrates it on the grid ``t``): integrated for
  1,000 steps of 0.003 s and cut at the first sample within
  :data:`CONVERGENCE_TOL` (Log-Euclidean) of the goal. RiemannianFlow's
  pairing scores that rollout, held at its last state up to 1,000 samples if
  it converged sooner; SDS-RM's scores its first 1,000 samples, i.e. the
  system integrated on the demonstration's own grid, as SDS-RM does.

Training and reproduction times are wall times of each call, measured inside
the trials; with ``n_jobs > 1`` they run beside the other trials.
"""

from __future__ import annotations

import inspect
import time
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np
import pandas as pd

from evaluation.experiments.rlasa import dataset as data
from evaluation.experiments.rlasa.cli import QUICK_SHAPES, add_arguments, default_methods, options
from evaluation.experiments.rlasa.protocols import (
    PROTOCOLS,
    PUBLISHED_SOURCE,
    SDSRM_SHAPES,
    held_out_splits,
    pairing_scale,
    published_riemannianflow,
    riemannianflow_score,
    sdsrm_indices,
    sdsrm_score,
    sdsrm_statistics,
    wins,
)
from evaluation.harness import check_methods, make_policy
from evaluation.parallel import Trial, run_trials
from evaluation.registry import ExperimentResult
from evaluation.settings import Settings
from methods import Policy, registry
from spd_envs import Demonstration, manifold
from spd_envs._validation import distinct_choices

__all__ = [
    "CONVERGENCE_TOL",
    "MAX_STEPS",
    "QUICK_SHAPES",
    "add_arguments",
    "default_methods",
    "options",
    "rlasa",
    "rollout",
]

#: Largest number of steps of a state-driven rollout.
MAX_STEPS = 1000
#: A state-driven rollout has converged within this Log-Euclidean distance of the goal
#: (0.1 LASA units).
CONVERGENCE_TOL = 1e-3
PUBLISHED_LABEL = "RiemannianFlow (published)"


# --------------------------------------------------------------------------- methods


def _label(spec: str) -> str:
    try:
        return str(registry.label(spec))
    except (KeyError, ValueError):
        return spec


def _make(spec: str, settings: Settings, random_state: int) -> Policy:
    """An unfitted policy for ``spec`` with the settings' hyper-parameters and the trial's seed."""
    return make_policy(spec, settings, random_state)


def _takes_start(policy: Policy) -> bool:
    return "start" in inspect.signature(policy.reproduce).parameters


def rollout(
    policy: Policy, demo: Demonstration, *, goal: bool = False
) -> dict[str, np.ndarray | int | bool]:
    """Reproduce ``demo`` from its first sample (module docstring: time- vs state-driven).

    With ``goal``, a policy that takes one (``supports_goal_switching``) is also
    given the demonstration's last sample as its goal (benchmarks whose
    demonstrations end at different goals; R-LASA's share one).

    Returns
    -------
    dict
        ``grid``: the reproduction on the demonstration's times (n, m, m), for
        SDS-RM's protocol; ``paired``: the samples RiemannianFlow's pairing
        sees; ``n_steps``: steps until converged (state-driven) or n - 1;
        ``converged``: whether a state-driven rollout reached
        :data:`CONVERGENCE_TOL` (None for time-driven ones).
    """
    kwargs = {"start": demo.X[0]} if _takes_start(policy) else {}
    if goal and policy.supports_goal_switching:
        kwargs["goal"] = demo.X[-1]
    n = demo.n_samples
    if not policy.autonomous:
        X = np.asarray(policy.reproduce(demo.t, **kwargs))
        return {"grid": X, "paired": X, "n_steps": n - 1, "converged": None}
    if "start" not in kwargs:
        raise ValueError(
            f"{type(policy).__name__} is autonomous but its reproduce takes no start; "
            "an autonomous policy must integrate from reproduce(t, start=X0)"
        )
    dt = float(demo.t[1] - demo.t[0])
    t = demo.t[0] + dt * np.arange(max(MAX_STEPS, n - 1) + 1)
    X = np.asarray(policy.reproduce(t, **kwargs))
    reached = np.flatnonzero(manifold.log_euclidean(X, demo.X[-1]) <= CONVERGENCE_TOL)
    last = int(reached[0]) if reached.size else MAX_STEPS
    paired = X[: last + 1]
    if paired.shape[0] < n:
        paired = np.concatenate([paired, np.repeat(paired[-1:], n - paired.shape[0], axis=0)])
    return {"grid": X[:n], "paired": paired, "n_steps": last, "converged": bool(reached.size)}


def _fit(spec: str, train: list[Demonstration], settings: Settings, seed: int) -> tuple:
    policy = _make(spec, settings, seed)
    tic = time.perf_counter()
    policy.fit(train)
    return policy, time.perf_counter() - tic


# --------------------------------------------------------------------------- one trial


def _non_spd(X: np.ndarray) -> int:
    """Samples that are not symmetric positive definite (non-finite, or an eigenvalue <= 0)."""
    finite = np.all(np.isfinite(X), axis=(-2, -1))
    low = np.full(X.shape[0], -np.inf)
    if finite.any():
        low[finite] = np.linalg.eigvalsh(0.5 * (X[finite] + np.swapaxes(X[finite], -1, -2)))[:, 0]
    return int(np.sum(low <= 0))


def _tangent_or_nan(X: np.ndarray) -> np.ndarray:
    """:func:`~evaluation.experiments.rlasa.dataset.tangent`, NaN for the samples off the cone."""
    out = np.full(X.shape[:-2] + (3,), np.nan)
    finite = np.all(np.isfinite(X), axis=(-2, -1))
    ok = finite.copy()
    ok[finite] = np.linalg.eigvalsh(X[finite])[:, 0] > 0
    if ok.any():
        out[ok] = data.tangent(X[ok])
    return out


def _score(
    demo: Demonstration, out: dict, center: np.ndarray, scale: np.ndarray, protocols: set
) -> dict[str, dict]:
    """The protocols' scores; NaN where the reproduction left the SPD cone (then counted)."""
    v = demo.meta["tangent"]
    bad = max(_non_spd(out["paired"]), _non_spd(out["grid"]))
    scores: dict[str, dict] = {"common": {"non_spd_samples": bad}}
    if bad:
        scores["riemannianflow"] = {"mean_log_euclidean": np.nan, "max_log_euclidean": np.nan,
                                    "n_generated": int(out["paired"].shape[0])}
        scores["sdsrm"] = {k: np.nan for k in ("rmse", "final_error", "initial_distance",
                                                "converged_10", "converged_5")}
        return scores
    if protocols & {"riemannianflow", "held-out"}:
        scores["riemannianflow"] = riemannianflow_score(
            demo.X, out["paired"], v, data.tangent(out["paired"]), center, scale
        )
    if protocols & {"sdsrm", "held-out"}:
        scores["sdsrm"] = sdsrm_score(v, data.tangent(out["grid"]))
    return scores


def _rlasa_trial(
    ss: np.random.SeedSequence,
    *,
    shape: str,
    method: str,
    protocols: Sequence[str],
    settings: Settings,
    seed: int,
) -> dict[str, pd.DataFrame]:
    demos = data.load(shape)
    center, scale = pairing_scale(np.concatenate([d.meta["tangent"] for d in demos]))
    random_state = int(ss.generate_state(1, dtype=np.uint32)[0])
    chosen = set(protocols)
    base = {"shape": shape, "method": method, "seed": seed}
    rows, profiles = [], []
    fit_protocols = [p for p in ("riemannianflow", "sdsrm")
                     if p in chosen and (p != "sdsrm" or shape in SDSRM_SHAPES)]
    if fit_protocols:
        policy, train_s = _fit(method, demos, settings, random_state)
        for k, demo in enumerate(demos):
            tic = time.perf_counter()
            out = rollout(policy, demo)
            repro_s = time.perf_counter() - tic
            scores = _score(demo, out, center, scale, set(fit_protocols))
            common = {**base, "demo": k, "train_demos": "0 1 2 3", "train_s": train_s,
                      "reproduce_s": repro_s, "n_steps": out["n_steps"],
                      "state_converged": out["converged"], **scores["common"]}
            for protocol in fit_protocols:
                rows.append({**common, "protocol": protocol, **scores[protocol]})
            idx = sdsrm_indices(demo.n_samples)
            profiles.append(
                _profile(shape, method, k, demo.t[idx], _tangent_or_nan(out["grid"][idx]))
            )
    if "held-out" in chosen:
        for train, k in held_out_splits(len(demos)):
            policy, train_s = _fit(method, [demos[j] for j in train], settings, random_state)
            tic = time.perf_counter()
            out = rollout(policy, demos[k])
            repro_s = time.perf_counter() - tic
            scores = _score(demos[k], out, center, scale, {"held-out"})
            rows.append({**base, "demo": k, "train_demos": " ".join(map(str, train)),
                         "train_s": train_s, "reproduce_s": repro_s, "n_steps": out["n_steps"],
                         "state_converged": out["converged"], "protocol": "held-out",
                         **scores["common"],
                         **scores["riemannianflow"], **scores["sdsrm"]})
    return {"rows": pd.DataFrame(rows), "profiles": pd.concat(profiles, ignore_index=True)
            if profiles else pd.DataFrame()}


def _profile(shape: str, source: str, demo: int, t: np.ndarray, v: np.ndarray) -> pd.DataFrame:
    return pd.DataFrame({"shape": shape, "source": source, "demo": demo, "t": t,
                         "v11": v[:, 0], "v22": v[:, 1], "v12_sqrt2": v[:, 2]})


# --------------------------------------------------------------------------- summaries

_COLUMNS = ["shape", "demo", "method", "protocol", "seed", "train_demos",
            "mean_log_euclidean", "max_log_euclidean", "n_generated", "rmse", "final_error",
            "initial_distance", "converged_10", "converged_5", "train_s", "reproduce_s",
            "n_steps", "state_converged", "non_spd_samples"]


def _tidy(frames: list[pd.DataFrame]) -> pd.DataFrame:
    rows = pd.concat([f for f in frames if len(f)], ignore_index=True)
    for col in _COLUMNS:
        if col not in rows:
            rows[col] = np.nan
    for col in ("converged_10", "converged_5", "state_converged"):
        rows[col] = rows[col].astype("boolean")
    rows["n_generated"] = rows["n_generated"].astype("Int64")
    return rows[_COLUMNS]


def _per_shape(rows: pd.DataFrame, methods: list[str], shapes: list[str]) -> pd.DataFrame:
    """RiemannianFlow's protocol per shape: published mean and max beside each method's."""
    published = published_riemannianflow().set_index("shape").loc[shapes]
    rf = rows[rows["protocol"] == "riemannianflow"]
    by = rf.groupby(["shape", "method"])
    # skipna=False: a shape with a rollout that left the cone has no score, not a better one
    mean = by["mean_log_euclidean"].agg(lambda x: x.mean(skipna=False)).unstack("method")
    peak = by["max_log_euclidean"].agg(lambda x: x.max(skipna=False)).unstack("method")
    table = pd.DataFrame({"shape": shapes, "published_mean": published["avg_log_euclidean"].values})
    for m in methods:
        table[f"{m}_mean"] = mean[m].reindex(shapes).to_numpy() if m in mean else np.nan
    table["published_max"] = published["max_log_euclidean"].values
    for m in methods:
        table[f"{m}_max"] = peak[m].reindex(shapes).to_numpy() if m in peak else np.nan
    return table


def _sdsrm_table(rows: pd.DataFrame, methods: list[str]) -> pd.DataFrame:
    sel = rows[rows["protocol"] == "sdsrm"]
    out = []
    for m in methods:
        group = sel[sel["method"] == m]
        if not len(group):
            continue
        rmse = sdsrm_statistics(group["rmse"])
        train = sdsrm_statistics(group.groupby(["shape", "seed"])["train_s"].first())
        out.append({
            "method": m, "label": _label(m), "n_shapes": group["shape"].nunique(),
            "n_rollouts": len(group),
            **{f"rmse_{k}": v for k, v in rmse.items()},
            "convergence_10": float(group["converged_10"].fillna(False).astype(float).mean()),
            "convergence_5": float(group["converged_5"].fillna(False).astype(float).mean()),
            **{f"train_s_{k}": v for k, v in train.items()},
        })
    return pd.DataFrame(out)


def _times(rows: pd.DataFrame, methods: list[str]) -> pd.DataFrame:
    out = []
    for m in methods:
        group = rows[rows["method"] == m]
        fits = group[group["protocol"] != "held-out"].drop_duplicates(["shape", "seed", "demo"])
        held = group[group["protocol"] == "held-out"]
        row = {"method": m, "label": _label(m)}
        for name, sel in (("train_4_demos", fits.drop_duplicates(["shape", "seed"])),
                          ("train_3_demos", held)):
            row[f"{name}_s_median"] = float(sel["train_s"].median()) if len(sel) else np.nan
            row[f"{name}_s_max"] = float(sel["train_s"].max()) if len(sel) else np.nan
        both = pd.concat([fits, held])
        row["reproduce_s_median"] = float(both["reproduce_s"].median())
        row["reproduce_s_max"] = float(both["reproduce_s"].max())
        row["n_steps_median"] = float(both["n_steps"].median())
        out.append(row)
    return pd.DataFrame(out)


def _table(rows: pd.DataFrame, per_shape: pd.DataFrame, sdsrm: pd.DataFrame,
           methods: list[str]) -> pd.DataFrame:
    """The README table: one row per method, the published one first."""
    out = [{"method": "riemannianflow", "label": PUBLISHED_LABEL,
            "mean_log_euclidean": float(per_shape["published_mean"].mean()),
            "wins": np.nan, "n_shapes": len(per_shape)}]
    for m in methods:
        group = rows[rows["method"] == m]
        rf = group[group["protocol"] == "riemannianflow"]
        held = group[group["protocol"] == "held-out"]
        row: dict[str, Any] = {"method": m, "label": _label(m)}
        col = f"{m}_mean"
        if len(rf):
            ok = per_shape[col].notna()
            row["mean_log_euclidean"] = float(per_shape[col].mean(skipna=False))
            row["wins"] = wins(per_shape.loc[ok, col], per_shape.loc[ok, "published_mean"])
            row["n_shapes"] = int(ok.sum())
        s = sdsrm[sdsrm["method"] == m] if len(sdsrm) else sdsrm
        if len(s):
            row["sdsrm_rmse"] = float(s["rmse_mean"].iloc[0])
            row["sdsrm_convergence_10"] = float(s["convergence_10"].iloc[0])
            row["sdsrm_convergence_5"] = float(s["convergence_5"].iloc[0])
        if len(held):
            row["held_out_mean_log_euclidean"] = float(held.groupby("shape")[
                "mean_log_euclidean"].agg(lambda x: x.mean(skipna=False)).mean(skipna=False))
        rollouts = group.drop_duplicates(["shape", "seed", "demo", "train_demos"])
        row["non_spd_rollouts"] = int((rollouts["non_spd_samples"] > 0).sum())
        fits = group[group["protocol"] != "held-out"].drop_duplicates(["shape", "seed"])
        if len(fits):
            row["train_s_mean"] = float(fits["train_s"].mean())
        out.append(row)
    order = ["method", "label", "mean_log_euclidean", "wins", "n_shapes", "sdsrm_rmse",
             "sdsrm_convergence_10", "sdsrm_convergence_5", "held_out_mean_log_euclidean",
             "train_s_mean", "non_spd_rollouts"]
    table = pd.DataFrame(out)
    for col in order:
        if col not in table:
            table[col] = np.nan
    table["wins"] = table["wins"].astype("Int64")
    return table[order]


def _demo_profiles(shapes: list[str]) -> pd.DataFrame:
    frames = []
    idx = sdsrm_indices(data.N_SAMPLES)
    t = data.DT * np.arange(data.N_SAMPLES)
    for shape in shapes:
        for k, v in enumerate(data.tangent_vectors(shape)):
            frames.append(_profile(shape, "demonstration", k, t[idx], v[idx]))
    return pd.concat(frames, ignore_index=True)


# --------------------------------------------------------------------------- the experiment


def _check_methods(methods: Sequence[str] | None) -> list[str]:
    specs = check_methods(methods, default_methods())
    for spec in specs:
        registry.make(spec)  # a spec of an unregistered method raises ValueError here
    return specs


def rlasa(
    settings: Settings | None = None,
    *,
    methods: Sequence[str] | None = None,
    shapes: Sequence[str] | None = None,
    protocols: Sequence[str] | None = None,
    seeds: Sequence[int] = (0,),
    n_jobs: int = 1,
    backend: str = "loky",
    scheduler: str | None = None,
    progress: Callable[[int, int], None] | None = None,
    quick: bool = False,
    first_seed_only: bool = False,
) -> ExperimentResult:
    """R-LASA SPD under RiemannianFlow's, SDS-RM's and the held-out protocol.

    Parameters
    ----------
    settings : Settings, optional
        ``dmp_params`` and ``gmr_params`` hold SPD-DMP's and GMR's
        hyper-parameters (their defaults when empty).
    methods : sequence of str, optional
        Method specs (``"spd-dmp"``, ``"gmr-10"``, ...); every registered
        method by default (:func:`default_methods`).
    shapes : sequence of str, optional
        From :data:`evaluation.experiments.rlasa.dataset.SHAPES`; all 30 by default,
        :data:`QUICK_SHAPES` with ``quick``.
    protocols : sequence of str, optional
        From :data:`evaluation.experiments.rlasa.protocols.PROTOCOLS`; all by default.
    seeds : sequence of int
        One trial per shape x method x seed; the seed reaches the methods that
        draw random numbers (``random_state``) through
        :func:`evaluation.parallel.trial_seed_sequence`.
    n_jobs, backend, scheduler, progress
        As :func:`evaluation.parallel.run_trials`.
    quick : bool
        3 shapes instead of 30 (when ``shapes`` is not given).
    first_seed_only : bool
        Run ``seeds[0]`` only: ``spd-eval rlasa`` sets it when ``--seeds`` is
        not given, since the data are fixed and a seed only reaches the
        random initializations of some methods (none by default).

    Returns
    -------
    ExperimentResult
        ``tables``: ``rlasa`` (one row per shape x demonstration x method x
        protocol x seed), ``rlasa_profiles`` (tangent coordinates at the goal of
        the demonstrations and reproductions on SDS-RM's 101 samples);
        ``summary``: ``rlasa_table`` (the README table), ``rlasa_per_shape``
        (published per-shape errors beside ours), ``rlasa_sdsrm`` (SDS-RM's
        table) and ``rlasa_times``.
    """
    settings = settings or Settings.default()
    methods = _check_methods(methods)
    shapes = distinct_choices(shapes, data.SHAPES, "shapes", QUICK_SHAPES if quick else data.SHAPES)
    protocols = distinct_choices(protocols, PROTOCOLS, "protocols", PROTOCOLS)
    seeds = [int(s) for s in seeds]
    if not seeds:
        raise ValueError("seeds must hold at least one seed; found none")
    if first_seed_only:
        seeds = seeds[:1]
    trials = [
        Trial(f"rlasa/{shape}/{method}", seed, _rlasa_trial,
              {"shape": shape, "method": method, "protocols": protocols,
               "settings": settings, "seed": seed})
        for shape in shapes for method in methods for seed in seeds
    ]
    tic = time.perf_counter()
    results = run_trials(trials, n_jobs=n_jobs, backend=backend, scheduler=scheduler,
                         progress=progress)
    wall = time.perf_counter() - tic
    rows = _tidy([r["rows"] for r in results])
    out = ExperimentResult("rlasa")
    out.tables["rlasa"] = rows
    out.tables["rlasa_profiles"] = pd.concat(
        [_demo_profiles(shapes)] + [r["profiles"] for r in results if len(r["profiles"])],
        ignore_index=True,
    )
    per_shape = _per_shape(rows, methods, shapes)
    sdsrm = _sdsrm_table(rows, methods)
    out.summary["rlasa_table"] = _table(rows, per_shape, sdsrm, methods)
    out.notes["rlasa_table"] = (
        f"{len(shapes)} shape(s), {len(seeds)} seed(s); mean_log_euclidean and wins "
        "(shapes where ours < published): RiemannianFlow's protocol, published numbers: "
        f"{PUBLISHED_SOURCE}; sdsrm_*: SDS-RM's protocol (RMSE in LASA units = 100 x "
        f"Log-Euclidean) on the first 26 shapes; held_out: learned from 3 demos, scored on "
        f"the 4th; train_s: fit on 4 demos, seconds ({wall:.1f} s wall for the run, "
        f"n_jobs={n_jobs}); non_spd_rollouts: reproductions with a sample outside the SPD cone "
        "(scored NaN, so their shape has no score and no win)"
    )
    if "riemannianflow" in protocols:
        out.summary["rlasa_per_shape"] = per_shape
        out.notes["rlasa_per_shape"] = (
            "RiemannianFlow's protocol per shape: mean and max Log-Euclidean error over "
            "4 x 1000 paired samples; published_*: RiemannianFlow's own errors"
        )
    if len(sdsrm):
        out.summary["rlasa_sdsrm"] = sdsrm
        out.notes["rlasa_sdsrm"] = (
            "SDS-RM's protocol: RMSE over 101 samples of the tangent error in LASA units, "
            "statistics over shapes x demos (std with 1/(N-1), as MATLAB), convergence: "
            "final error < 10 % / 5 % of the initial distance to the goal, training time "
            "per shape (4 demos, 1000 samples each)"
        )
    out.summary["rlasa_times"] = _times(rows, methods)
    out.notes["rlasa_times"] = (
        f"wall seconds per call measured inside the trials (n_jobs={n_jobs}, so with "
        "n_jobs > 1 beside the other trials); reproduce: one rollout of 1000 samples "
        "(state-driven: up to 1000 steps)"
    )
    return out
