"""The harness every experiment builds on: the demonstration, the methods, the trials.

- :func:`demonstration` (and its seed, arguments and recording environment):
  the paper's demonstration recorded in the environment, the same for every
  method of a seed;
- :func:`make_policy`, :func:`policy_params`: an unfitted policy of a method
  spec with the hyper-parameters of :class:`~evaluation.settings.Settings`;
- :func:`check_methods`: validated method specs, or the experiment's defaults;
- :func:`run_methods`: one trial per method and seed on
  :func:`evaluation.parallel.run_trials`;
- :func:`table_one`: measured times beside the paper's Table I.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

import numpy as np
import pandas as pd

from evaluation.parallel import Trial, run_trials, trial_seed_sequence
from evaluation.settings import PAPER_TABLE_I, Settings
from methods import registry
from spd_envs import demos

__all__ = [
    "check_methods",
    "demonstration",
    "demonstration_kwargs",
    "demonstration_seed",
    "make_policy",
    "policy_params",
    "recording_environment",
    "run_methods",
    "seed_int",
    "table_one",
]


def seed_int(ss: np.random.SeedSequence) -> int:
    return int(ss.generate_state(1, dtype=np.uint32)[0])


def demonstration_seed(seed: int) -> int:
    """Seed of the demonstration's recording under the user's ``seed``.

    Shared by every trial of that seed, so all methods learn the same
    demonstration and episodes see the same external force profile.
    """
    return seed_int(trial_seed_sequence("demonstration", seed))


def demonstration_kwargs(settings: Settings, seed: int) -> dict[str, Any]:
    """Keyword arguments of :func:`spd_envs.demos.rotating_stiffness` for :func:`demonstration`.

    ``seed`` is :func:`demonstration_seed` unless ``settings.demo_params`` sets
    its own; the other arguments are ``settings.demo_params``.
    """
    return {"seed": demonstration_seed(seed), **settings.demo_params}


def recording_environment(settings: Settings, seed: int) -> tuple[dict[str, Any], int]:
    """The environment arguments and reset seed of the demonstration's recording.

    The force profile and ``env_kwargs`` that :func:`demonstration` records
    under, so an episode with these sees the same external forces; callers
    add their own arguments (and ``settings.env_params``) on top.
    """
    recording = demonstration_kwargs(settings, seed)
    params = {
        "force": recording.get("force", demos.DEFAULT_FORCE),
        **recording.get("env_kwargs", {}),
    }
    return params, int(recording["seed"])


def demonstration(settings: Settings, seed: int) -> Any:
    """The paper's demonstration (:func:`spd_envs.demos.rotating_stiffness`).

    Recorded in the environment under :func:`demonstration_seed` (unless
    ``settings.demo_params`` sets its own ``seed``), with the other arguments
    from ``settings.demo_params``.
    """
    return demos.rotating_stiffness(**demonstration_kwargs(settings, seed))


def policy_params(
    spec: str, settings: Settings, random_state: int | None = None
) -> dict[str, Any]:
    """Keyword arguments of :func:`methods.make` for ``spec`` under ``settings``.

    ``random_state`` (where the method takes one), then the method's
    hyper-parameters in ``settings`` (``dmp_params``, ``gmr_params`` or
    ``method_params[name]``), then the spec's own (``n_states=4`` of ``"gmr-4"``).
    """
    name, spec_params = registry.parse_spec(spec)
    params: dict[str, Any] = {}
    if random_state is not None and registry.accepts(name, "random_state"):
        params["random_state"] = random_state
    params.update(settings.params_of(name))
    params.update(spec_params)
    return params


def make_policy(spec: str, settings: Settings, random_state: int | None = None) -> Any:
    """An unfitted policy of the method ``spec`` (``"spd-dmp"``, ``"gmr-4"``, ...).

    Parameters
    ----------
    spec : str
        A method spec of :func:`methods.parse_spec`.
    settings : Settings
        Holds the methods' hyper-parameters (:meth:`Settings.params_of`).
    random_state : int, optional
        Seed from the trial's stream, for methods that draw random numbers.
    """
    name, _ = registry.parse_spec(spec)
    return registry.make(name, **policy_params(spec, settings, random_state))


def check_methods(specs: Sequence[str] | str | None, default: Sequence[str]) -> list[str]:
    """Validated method specs: ``default`` when None, else distinct registered specs.

    Raises
    ------
    ValueError
        On an empty list, a repeated spec or one no registered method matches.
    """
    if specs is None:
        return list(default)
    values = [specs] if isinstance(specs, str) else list(specs)
    if not values or len(set(values)) != len(values):
        raise ValueError(
            f"methods must be a non-empty list of distinct method specs; found {values!r}"
        )
    for spec in values:
        registry.parse_spec(spec)
    return values


def run_methods(
    name: str,
    trial: Callable[..., Any],
    specs: Sequence[str],
    seeds: Sequence[int],
    kwargs: dict[str, Any],
    *,
    n_jobs: int = 1,
    backend: str = "loky",
    scheduler: str | None = None,
    progress: Callable[[int, int], None] | None = None,
) -> list[Any]:
    """Run ``trial`` once per method spec and seed; the results in that order (methods first).

    The trial ``f"{name}/{spec}"`` of seed ``s`` is called with ``kwargs``,
    ``seed=s`` and ``method=spec`` (:class:`evaluation.parallel.Trial`), on
    :func:`evaluation.parallel.run_trials` with ``n_jobs``, ``backend``,
    ``scheduler`` and ``progress``.
    """
    trials = [Trial(f"{name}/{m}", s, trial, {**kwargs, "seed": s, "method": m})
              for m in specs for s in seeds]
    return run_trials(trials, n_jobs=n_jobs, backend=backend, scheduler=scheduler,
                      progress=progress)


def table_one(timing: pd.DataFrame) -> pd.DataFrame:
    """Our median times beside the paper's Table I, with speed-ups and ratios to SPD-DMP.

    Parameters
    ----------
    timing : pandas.DataFrame
        One row per method spec: ``method``, ``learning_s_median`` and
        ``reproduction_s_median`` (seconds per call).

    Returns
    -------
    pandas.DataFrame
        ``learning_s`` and ``reproduction_s`` (ours), ``paper_*_s`` (the paper's,
        NaN for a method it does not report), ``*_speedup_vs_paper`` = paper /
        ours, and ``*_vs_spd_dmp`` = time / SPD-DMP's time, ours and the
        paper's (NaN without ``"spd-dmp"`` among the methods).
    """
    table = pd.DataFrame({
        "method": timing["method"],
        "learning_s": timing["learning_s_median"],
        "paper_learning_s": [PAPER_TABLE_I.get(m, (np.nan, np.nan))[0] for m in timing["method"]],
        "reproduction_s": timing["reproduction_s_median"],
        "paper_reproduction_s": [
            PAPER_TABLE_I.get(m, (np.nan, np.nan))[1] for m in timing["method"]
        ],
    })
    for what in ("learning", "reproduction"):
        table[f"{what}_speedup_vs_paper"] = table[f"paper_{what}_s"] / table[f"{what}_s"]
    dmp = table["method"] == "spd-dmp"
    for what in ("learning", "reproduction"):
        for col in (f"{what}_s", f"paper_{what}_s"):
            reference = table.loc[dmp, col].iloc[0] if dmp.any() else np.nan
            table[col.replace("_s", "") + "_vs_spd_dmp"] = table[col] / reference
    order = ["method", "learning_s", "paper_learning_s", "learning_speedup_vs_paper",
             "reproduction_s", "paper_reproduction_s", "reproduction_speedup_vs_paper",
             "learning_vs_spd_dmp", "paper_learning_vs_spd_dmp",
             "reproduction_vs_spd_dmp", "paper_reproduction_vs_spd_dmp"]
    return table[order]
