"""The paper's three experiments (Section IV), as functions returning DataFrames.

Each experiment builds its trials (one per method x setting x seed), runs them
with :func:`evaluation.parallel.run_trials`, and returns an
:class:`ExperimentResult` whose ``tables`` are tidy DataFrames (written as CSV
by ``spd-eval``) and whose ``summary`` tables are the ones printed and pasted
into papers. Timings (``compare``) are measured afterwards in this process, one
call at a time. The settings live in :mod:`evaluation.settings`.

1. :func:`reproduce`: each DMP learns the demonstration recorded in the
   environment, reproduces it, and drives the environment (Figs. 1 and 2).
2. :func:`goal_switch`: the goal rotated by 90 degrees at the middle of the
   movement; d1 to the demonstration before the switch, d2 to the new goal
   after it (Figs. 3 and 4).
3. :func:`compare`: SPD-DMP against the Riemannian GMM/GMR with 1, 4, 7 and 10
   states and the three baseline DMPs: errors, learning and reproduction
   times beside the paper's Table I (Fig. 5).

Each takes ``methods=``, a list of method specs of the registry
(:func:`methods.parse_spec`: ``"spd-dmp"``, ``"gmr-4"``, any registered
name); the defaults, registered with each experiment,
are the four DMPs of :data:`evaluation.settings.DMP_METHODS` (SPD-DMP and
the Euclidean, Cholesky and Log-Euclidean DMPs), with the paper's GMM/GMR
before them in ``compare``. A method that cannot run an experiment
(goal switching without ``supports_goal_switching``) gets rows whose
``status`` says so, with no errors.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

import numpy as np
import pandas as pd

from evaluation.episode import make_env, run_episode, stiffness_columns
from evaluation.experiments.paper.cli import method_names
from evaluation.harness import (
    check_methods,
    demonstration,
    make_policy,
    recording_environment,
    run_methods,
    seed_int,
    table_one,
)
from evaluation.metrics import error_table
from evaluation.parallel import trial_seed_sequence
from evaluation.registry import ExperimentResult
from evaluation.settings import DEFAULT_SEEDS, DMP_METHODS, Settings
from evaluation.timing import time_call
from methods import registry
from spd_envs import manifold

__all__ = [
    "compare",
    "goal_switch",
    "method_names",
    "reproduce",
    "rotate_goal",
]


# --------------------------------------------------------------------------- building blocks


def rotate_goal(goal: np.ndarray, angle: float) -> np.ndarray:
    """:math:`R(\\theta)^T X_g R(\\theta)`, the goal rotated by ``angle`` in the (x, y) plane."""
    m = goal.shape[-1]
    r = np.eye(m)
    c, s = np.cos(angle), np.sin(angle)
    r[:2, :2] = [[c, -s], [s, c]]
    out = r.T @ goal @ r
    return 0.5 * (out + out.T)


def _stiffness(frame: pd.DataFrame, m: int) -> np.ndarray:
    return manifold.mat(frame[stiffness_columns(m)].to_numpy())


def _profile_frame(source: str, t: np.ndarray, X: np.ndarray, positions: Any) -> pd.DataFrame:
    m = X.shape[-1]
    columns: dict[str, Any] = {"source": source, "step": np.arange(t.size), "time": t}
    vecs = manifold.vec(X)
    for k, name in enumerate(stiffness_columns(m)):
        columns[name] = vecs[:, k]
    if positions is not None:
        positions = np.asarray(positions)
        for k in range(positions.shape[1]):
            columns[f"position_{k}"] = positions[:, k]
    return pd.DataFrame(columns)


def _episode(
    policy: Any, demo: Any, settings: Settings, seed: int, **kwargs: Any
) -> pd.DataFrame:
    """Run ``policy`` in an environment set up as the demonstration's recording.

    The force profile, seed and environment arguments of :func:`demonstration`
    (so the same forces act), and the demonstration as the reference, so the
    reward is minus the Log-Euclidean distance to it; ``settings.env_params``
    override.
    """
    recorded, reset_seed = recording_environment(settings, seed)
    params = {**recorded, "reference": demo.X, **settings.env_params}
    env = make_env(dim=demo.dim, dt=float(demo.t[1] - demo.t[0]), n_steps=demo.n_samples,
                   **params)
    try:
        return run_episode(env, policy, seed=reset_seed, n_steps=demo.n_samples, **kwargs)
    finally:
        env.close()


def _log_euclidean_max(a: np.ndarray, b: np.ndarray) -> float:
    """Largest Log-Euclidean distance between SPD pairs ``a[l]``, ``b[l]`` (NaN if none).

    Pairs with a sample off the SPD cone have no distance and are skipped;
    ``non_spd_fraction`` counts those samples.
    """
    ok = np.asarray(manifold.is_spd(a)) & np.asarray(manifold.is_spd(b))
    return float(manifold.log_euclidean(a[ok], b[ok]).max()) if ok.any() else float("nan")


def _try_episode(
    policy: Any, demo: Any, settings: Settings, seed: int, **kwargs: Any
) -> tuple[pd.DataFrame | None, str]:
    """:func:`_episode`, or None and the status saying why the environment stopped it.

    An action the environment refuses (outside its stiffness bounds, or not
    positive definite, as the entry-wise DMP's can be) is a result of the
    method, not a failure of the experiment.
    """
    try:
        return _episode(policy, demo, settings, seed, **kwargs), "ok"
    except ValueError as exc:
        return None, f"episode stopped: {exc}"


def _tag(frame: pd.DataFrame, **labels: Any) -> pd.DataFrame:
    front = pd.DataFrame({k: [v] * len(frame) for k, v in labels.items()}, index=frame.index)
    return pd.concat([front, frame], axis=1)


def _mean_over_seeds(df: pd.DataFrame, keys: Sequence[str]) -> pd.DataFrame:
    numeric = [c for c in df.columns if c not in (*keys, "seed")
               and pd.api.types.is_numeric_dtype(df[c]) and not pd.api.types.is_bool_dtype(df[c])]
    flags = [c for c in df.columns if pd.api.types.is_bool_dtype(df[c])]
    grouped = df.groupby(list(keys), sort=False, dropna=False)
    out = grouped[numeric].mean()
    for c in flags:
        out[c] = grouped[c].agg(lambda v: bool(v.all()) if v.notna().any() else pd.NA)
        out[c] = out[c].astype("boolean")
    out.insert(0, "seeds", grouped["seed"].count())
    return out.reset_index()


def _labels(specs: Sequence[str]) -> str:
    return ", ".join(registry.label(spec) for spec in specs)


# --------------------------------------------------------------------------- 1. reproduce


def _reproduce_trial(
    ss: np.random.SeedSequence, *, settings: Settings, seed: int, method: str
) -> dict:
    demo = demonstration(settings, seed)
    policy = make_policy(method, settings, random_state=seed_int(ss)).fit(demo)
    X_hat = policy.reproduce()
    episode, status = _try_episode(policy, demo, settings, seed)
    X_ep = None if episode is None else _stiffness(episode, demo.dim)
    summaries, per_time = [], []
    for setting, X in (("reproduce", X_hat), ("episode", X_ep)):
        if X is None:
            continue
        err = error_table(demo.X, X, t=demo.t)
        row = {"method": method, "setting": setting, "seed": seed, "status": "ok",
               **err.summary.iloc[0]}
        if setting == "episode":
            row["act_vs_reproduce_log_euclidean_max"] = _log_euclidean_max(X_ep, X_hat)
            if demo.positions is not None:
                dev = episode[[f"position_{k}" for k in range(demo.positions.shape[1])]]
                row["position_deviation_max"] = float(
                    np.abs(dev.to_numpy() - demo.positions).max()
                )
            row["energy_injected_total"] = float(episode["energy_injected"].sum())
        summaries.append(row)
        per_time.append(_tag(err.per_time, method=method, setting=setting, seed=seed))
    if episode is None:
        summaries.append({"method": method, "setting": "episode", "seed": seed,
                          "status": status})
    frames = [_profile_frame("demonstration", demo.t, demo.X, demo.positions),
              _profile_frame("reproduce", demo.t, X_hat, demo.positions)]
    if episode is not None:
        positions = episode[[c for c in episode.columns if c.startswith("position_")]]
        frames.append(_profile_frame("episode", demo.t, X_ep, positions.to_numpy()))
    return {
        "summary": pd.DataFrame(summaries),
        "per_time": pd.concat(per_time, ignore_index=True),
        "profiles": _tag(pd.concat(frames, ignore_index=True), method=method, seed=seed),
        "episode": pd.DataFrame() if episode is None else _tag(episode, method=method,
                                                               seed=seed),
    }


def _collect(
    name: str, results: list[dict], keys: Sequence[str], flags: Sequence[str] = ()
) -> ExperimentResult:
    out = ExperimentResult(name)
    stem = name.replace("-", "_")
    for part in results[0]:
        frames = [r[part] for r in results if not r[part].empty]
        out.tables[stem if part == "summary" else f"{stem}_{part}"] = (
            pd.concat(frames, ignore_index=True) if frames else pd.DataFrame()
        )
    for flag in flags:  # missing where a method was not run: True, False or <NA>
        if flag in out.tables[stem]:
            out.tables[stem][flag] = out.tables[stem][flag].astype("boolean")
    out.summary[f"{stem}_summary"] = _mean_over_seeds(out.tables[stem], keys)
    return out


def reproduce(
    settings: Settings | None = None,
    *,
    methods: Sequence[str] | None = None,
    seeds: Sequence[int] = DEFAULT_SEEDS,
    n_jobs: int = 1,
    backend: str = "loky",
    scheduler: str | None = None,
    progress: Callable[[int, int], None] | None = None,
) -> ExperimentResult:
    """Experiment 1: learn and reproduce the demonstration; distances over time.

    Per method and seed, the method (by default each of the four DMPs,
    with the hyper-parameters of ``settings``) is fitted on the demonstration,
    reproduced on its time grid (``setting="reproduce"``) and run in the
    environment through :func:`evaluation.episode.run_episode` under the
    demonstration's force profile (``setting="episode"``).

    Returns
    -------
    ExperimentResult
        ``tables``: ``reproduce`` (errors: ``log_euclidean_distance_mean`` ...,
        ``act_vs_reproduce_log_euclidean_max``), ``reproduce_per_time``,
        ``reproduce_profiles`` (stiffness and position of the demonstration,
        the reproduction and the episode), ``reproduce_episode``;
        ``summary``: ``reproduce_summary``.
    """
    settings = settings or Settings.default()
    specs = check_methods(methods, DMP_METHODS)
    results = run_methods("reproduce", _reproduce_trial, specs, seeds, {"settings": settings},
                          n_jobs=n_jobs, backend=backend, scheduler=scheduler, progress=progress)
    out = _collect("reproduce", results, ("method", "setting", "status"))
    out.notes["reproduce_summary"] = (
        f"{_labels(specs)} vs the demonstration; errors are means over samples, then over "
        f"{len(seeds)} seed(s); 'episode' = the policy run in the environment"
    )
    return out


# --------------------------------------------------------------------------- 2. goal switch


def _switch(demo: Any, settings: Settings) -> tuple[int, float, np.ndarray]:
    index = int(round(settings.switch_fraction * (demo.n_samples - 1)))
    if not 0 < index < demo.n_samples - 1:
        raise ValueError(
            f"settings.switch_fraction must put the switch inside the movement; found "
            f"{settings.switch_fraction!r} (sample {index} of {demo.n_samples})"
        )
    return index, float(demo.t[index]), rotate_goal(demo.X[-1], settings.switch_angle)


def _goal_switch_trial(
    ss: np.random.SeedSequence, *, settings: Settings, seed: int, method: str
) -> dict:
    demo = demonstration(settings, seed)
    index, t_switch, new_goal = _switch(demo, settings)
    policy = make_policy(method, settings, random_state=seed_int(ss))
    if not policy.supports_goal_switching:
        return _not_supported(method, seed, t_switch, demo, new_goal,
                              f"not run: {type(policy).__name__} has no goal to switch "
                              "(supports_goal_switching is False)")
    policy.fit(demo)
    X_hat = policy.reproduce(goal_switch=(t_switch, new_goal))
    episode, status = _try_episode(policy, demo, settings, seed,
                                   goal_switch=(t_switch, new_goal))
    X_ep = None if episode is None else _stiffness(episode, demo.dim)
    demo_step = float(manifold.log_euclidean(demo.X[1:], demo.X[:-1]).max())
    summaries, per_time = [], []
    for setting, X in (("reproduce", X_hat), ("episode", X_ep)):
        if X is None:
            continue
        d1 = error_table(demo.X[:index], X[:index], t=demo.t[:index])
        d2 = error_table(new_goal, X[index:], t=demo.t[index:])
        row = {"method": method, "setting": setting, "seed": seed, "status": "ok",
               "t_switch": t_switch}
        row.update({f"d1_{k}": v for k, v in d1.summary.iloc[0].items() if not k.endswith("final")})
        # after the switch: where it ends, and whether the profile stayed on the cone
        row.update({f"d2_{k}": v for k, v in d2.summary.iloc[0].items()
                    if k.endswith("final") or k in ("non_spd_fraction", "min_eigenvalue")})
        row["max_step_ratio"] = _log_euclidean_max(X[1:], X[:-1]) / demo_step
        row["goal_reached"] = bool(
            d2.summary["log_euclidean_distance_final"].iloc[0] <= settings.goal_tolerance
        )
        if setting == "episode":
            row["act_vs_reproduce_log_euclidean_max"] = _log_euclidean_max(X_ep, X_hat)
        summaries.append(row)
        for phase, err in (("d1", d1), ("d2", d2)):
            frame = err.per_time.copy()
            frame["step"] += 0 if phase == "d1" else index
            per_time.append(_tag(frame, method=method, setting=setting, seed=seed,
                                 distance=phase))
    if episode is None:
        summaries.append({"method": method, "setting": "episode", "seed": seed,
                          "status": status, "t_switch": t_switch})
    frames = [_profile_frame("demonstration", demo.t, demo.X, demo.positions),
              _profile_frame("reproduce", demo.t, X_hat, demo.positions)]
    if episode is not None:
        positions = episode[[c for c in episode.columns if c.startswith("position_")]]
        frames.append(_profile_frame("episode", demo.t, X_ep, positions.to_numpy()))
    frames.append(_profile_frame("new_goal", demo.t[-1:], new_goal[None], None))
    return {
        "summary": pd.DataFrame(summaries),
        "per_time": pd.concat(per_time, ignore_index=True),
        "profiles": _tag(pd.concat(frames, ignore_index=True), method=method, seed=seed,
                         t_switch=t_switch),
    }


def _not_supported(
    method: str, seed: int, t_switch: float, demo: Any, new_goal: np.ndarray, status: str
) -> dict:
    """The goal-switch rows of a method that cannot switch goals: ``status`` says why."""
    rows = [{"method": method, "setting": setting, "seed": seed, "status": status,
             "t_switch": t_switch} for setting in ("reproduce", "episode")]
    profiles = pd.concat([
        _profile_frame("demonstration", demo.t, demo.X, demo.positions),
        _profile_frame("new_goal", demo.t[-1:], new_goal[None], None),
    ], ignore_index=True)
    return {
        "summary": pd.DataFrame(rows),
        "per_time": pd.DataFrame(),
        "profiles": _tag(profiles, method=method, seed=seed, t_switch=t_switch),
    }


def goal_switch(
    settings: Settings | None = None,
    *,
    methods: Sequence[str] | None = None,
    seeds: Sequence[int] = DEFAULT_SEEDS,
    n_jobs: int = 1,
    backend: str = "loky",
    scheduler: str | None = None,
    progress: Callable[[int, int], None] | None = None,
) -> ExperimentResult:
    """Experiment 2: goal switching at the middle of the movement.

    The new goal is the demonstrated goal rotated by ``settings.switch_angle``
    (90 degrees); the switch is at the sample nearest ``settings.switch_fraction``
    of the movement. d1 is the distance to the demonstration before the
    switch, d2 the distance to the new goal from the switch on.
    ``max_step_ratio`` is the largest Log-Euclidean step of the profile over
    the demonstration's largest step (smoothness); ``goal_reached`` says
    whether the final d2 is within ``settings.goal_tolerance``;
    ``d2_non_spd_fraction`` and ``d2_min_eigenvalue`` say whether the
    profile left the SPD cone after the switch (the entry-wise DMP can). A method
    without goal switching gets rows with only ``status`` (why it was not run).

    Returns
    -------
    ExperimentResult
        ``tables``: ``goal_switch``, ``goal_switch_per_time`` (``distance`` is
        ``"d1"`` or ``"d2"``), ``goal_switch_profiles``;
        ``summary``: ``goal_switch_summary``.
    """
    settings = settings or Settings.default()
    specs = check_methods(methods, DMP_METHODS)
    results = run_methods("goal-switch", _goal_switch_trial, specs, seeds,
                          {"settings": settings}, n_jobs=n_jobs, backend=backend,
                          scheduler=scheduler, progress=progress)
    out = _collect("goal-switch", results, ("method", "setting", "status"),
                   flags=("goal_reached",))
    out.notes["goal_switch_summary"] = (
        f"goal rotated by {np.degrees(settings.switch_angle):g} degrees at "
        f"{settings.switch_fraction:g} of the movement; d1 to the demonstration before the "
        f"switch, d2 to the new goal after it; means over {len(seeds)} seed(s)"
    )
    return out


# --------------------------------------------------------------------------- 3. compare


def _compare_trial(
    ss: np.random.SeedSequence, *, settings: Settings, seed: int, method: str
) -> dict:
    demo = demonstration(settings, seed)
    policy = make_policy(method, settings, random_state=seed_int(ss)).fit(demo)
    err = error_table(demo.X, policy.reproduce(), t=demo.t)
    name, spec_params = registry.parse_spec(method)
    row = {
        "method": method,
        "model": registry.label(name),
        "n_states": spec_params.get("n_states"),
        "seed": seed,
        **err.summary.iloc[0],
        "goal_switching": bool(policy.supports_goal_switching),
    }
    summary = pd.DataFrame([row])
    summary["n_states"] = summary["n_states"].astype("Int64")  # blank but for GMR
    return {
        "summary": summary,
        "per_time": _tag(err.per_time, method=method, seed=seed),
    }


def _timings(settings: Settings, seed: int, specs: Sequence[str]) -> pd.DataFrame:
    demo = demonstration(settings, seed)
    rows = []
    for method in specs:
        random_state = seed_int(trial_seed_sequence(f"compare/{method}", seed))
        learn = time_call(lambda: make_policy(method, settings, random_state).fit(demo),
                          repeat=settings.timing_repeat, warmup=settings.timing_warmup)
        fitted = make_policy(method, settings, random_state).fit(demo)
        repro = time_call(fitted.reproduce, repeat=settings.timing_repeat,
                          warmup=settings.timing_warmup)
        rows.append({"method": method, **learn.as_dict("learning_s_"),
                     **repro.as_dict("reproduction_s_")})
    return pd.DataFrame(rows)


def compare(
    settings: Settings | None = None,
    *,
    methods: Sequence[str] | None = None,
    seeds: Sequence[int] = DEFAULT_SEEDS,
    n_jobs: int = 1,
    backend: str = "loky",
    scheduler: str | None = None,
    progress: Callable[[int, int], None] | None = None,
    timing: bool = True,
) -> ExperimentResult:
    """Experiment 3: SPD-DMP against the Riemannian GMM/GMR and the baseline DMPs.

    ``methods`` defaults to :func:`method_names` (GMR with each number of
    states of ``settings.gmr_states``, then SPD-DMP and the Euclidean,
    Cholesky and Log-Euclidean DMPs); the paper's Table I has no times for
    the baselines or other methods (NaN, printed blank), and the
    ``*_vs_spd_dmp`` ratios need ``"spd-dmp"`` among them. Errors per method
    and seed run as parallel trials. Learning (``fit``) and reproduction
    (``reproduce`` on the demonstration's 400-sample grid) times are then
    measured in this process, one call at a time, with
    :func:`evaluation.timing.time_call` (``settings.timing_repeat`` repeats after
    ``settings.timing_warmup`` warm-up calls) on the first seed's demonstration.

    Returns
    -------
    ExperimentResult
        ``tables``: ``compare`` (errors, one row per method x seed),
        ``compare_per_time``, ``compare_timing``; ``summary``:
        ``compare_summary`` (errors, means over seeds) and ``compare_table_i``
        (ours beside the paper's Table I, with the speed-ups over the paper's
        MATLAB times and the times relative to SPD-DMP in both).
    """
    settings = settings or Settings.default()
    specs = check_methods(methods, method_names(settings))
    results = run_methods("compare", _compare_trial, specs, seeds, {"settings": settings},
                          n_jobs=n_jobs, backend=backend, scheduler=scheduler, progress=progress)
    out = _collect("compare", results, ("method", "model", "n_states"))
    out.notes["compare_summary"] = (
        f"errors against the demonstration, means over samples then {len(seeds)} seed(s)"
    )
    if timing:
        times = _timings(settings, seeds[0], specs)
        out.tables["compare_timing"] = times
        out.summary["compare_table_i"] = table_one(times)
        out.notes["compare_table_i"] = (
            f"times in seconds, medians of {settings.timing_repeat} repeats after "
            f"{settings.timing_warmup} warm-up call(s), measured one job at a time "
            "(never in parallel); paper: MATLAB on an i9-8950HK; "
            "speedup_vs_paper = paper time / ours; *_vs_spd_dmp = time / SPD-DMP's time"
        )
    return out
