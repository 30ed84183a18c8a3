"""The trials of ``spd-eval contact``, one set for both tasks.

A :class:`ContactTask` holds what differs between the surface slide
(:mod:`~evaluation.experiments.contact.runner`) and the peg in hole
(:mod:`~evaluation.experiments.contact.peg`): the environment, the
demonstrations, the rotation to a new condition, the task-aligned stiffness,
one episode and the columns of its rows. The trials below run either task: a
method learned from the demonstrations (:func:`method_trial`), a constant
reference (:func:`constant_trial`) and a candidate of the grid searches
(:func:`tuning_trial`).
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import pandas as pd

from evaluation.harness import make_policy
from evaluation.settings import Settings
from methods.base import GoalSwitchingNotSupported
from spd_envs import Demonstration

__all__ = ["ContactTask", "best", "by_setting", "constant_profiles", "constant_trial",
           "episode_rows", "learned_profiles", "method_trial", "tuning_trial"]

#: When the goal switches to the rotated one in the ``goal switch`` setting (s).
SWITCH_TIME = 0.5

#: ``(setting, angle, condition)``: the condition is the slide's offset along the
#: normal (m) or the peg's lateral misalignment ``(dx, dy)`` (m).
Condition = tuple[str, float, Any]


@dataclass(frozen=True)
class ContactTask:
    """What a contact trial needs of its task (module-level functions, so that
    trials pickle for process-based backends).

    Attributes
    ----------
    name : str
        ``"slide"`` or ``"peg"``: the ``task`` column of the fit times.
    make_env : callable
        ``make_env()``: a new environment of the task.
    demonstrations : callable
        ``demonstrations(seed, times)``: the stiffness demonstrations.
    demo_angle : float
        The demonstrated surface angle or hole tilt (rad).
    rotation : callable
        ``rotation(angle)``: the rotation taking the demonstrated condition onto
        the one at ``angle``.
    aligned : callable
        ``aligned(angle)``: the task-aligned stiffness at ``angle`` (N/m).
    run : callable
        ``run(env, profile, angle, condition, trace=False)``: one episode's measures.
    angle_column, force_column : str
        The angle's column (degrees) of the rows and traces, the force's of the traces.
    condition_columns : callable
        ``condition_columns(condition)``: the condition's columns of an episode row.
    traced : callable
        ``traced(condition, conditions)``: whether the episode's trace is kept
        (never in the ``goal switch`` setting).
    tuning_measures : tuple of str
        The measures a grid-search candidate reports beside its success rate.
    rank : callable
        ``rank(score)``: the grid search's order, the highest best.
    label : dict
        Columns put first in each episode row.
    """

    name: str
    make_env: Callable[[], Any]
    demonstrations: Callable[[int, np.ndarray], list[Demonstration]]
    demo_angle: float
    rotation: Callable[[float], np.ndarray]
    aligned: Callable[[float], np.ndarray]
    run: Callable[..., dict[str, Any]]
    angle_column: str
    force_column: str
    condition_columns: Callable[[Any], dict[str, Any]]
    traced: Callable[[Any, Sequence[Condition]], bool]
    tuning_measures: tuple[str, ...]
    rank: Callable[[dict[str, Any]], tuple]
    label: dict[str, Any] = field(default_factory=dict)


def learned_profiles(policy: Any, times: np.ndarray, demos: Sequence[Demonstration],
                     demo_angle: float, conditions: Sequence[Condition],
                     rotation: Callable[[float], np.ndarray]) -> dict:
    """``{(setting, angle): (profile, goal_used)}`` of a fitted policy: the demonstrated
    profile; at a new angle the goal (the demonstrations' mean last stiffness) rotated
    by ``rotation(angle)``, or the demonstrated profile for a method without a goal
    (``goal_used`` False); the goal switched to the rotated one at ``SWITCH_TIME`` where
    the method supports it (absent otherwise)."""
    goal = np.mean([d.X[-1] for d in demos], axis=0)
    demo_key = ("demonstrated", round(demo_angle, 6))
    profiles: dict = {demo_key: (policy.reproduce(times), True)}
    for setting, angle, _ in conditions:
        key = (setting, round(angle, 6))
        if key in profiles:
            continue
        rot = rotation(angle)
        new_goal = rot @ goal @ rot.T
        if setting == "goal switch":
            if type(policy).supports_goal_switching:
                profiles[key] = (policy.reproduce(times, goal_switch=(SWITCH_TIME, new_goal)),
                                 True)
            continue
        try:
            profiles[key] = (policy.reproduce(times, goal=new_goal), True)
        except GoalSwitchingNotSupported:
            profiles[key] = (profiles[demo_key][0], False)
    return profiles


def constant_profiles(stiffness: np.ndarray | None, aligned: Callable[[float], np.ndarray],
                      horizon: int, conditions: Sequence[Condition]) -> dict:
    """``{(setting, angle): (profile, goal_used)}`` of a constant reference; ``None``:
    the task-aligned ``aligned(angle)`` of each condition (``goal_used`` True)."""
    profiles = {}
    for setting, angle, _ in conditions:
        k = aligned(angle) if stiffness is None else stiffness
        profiles[(setting, round(angle, 6))] = (np.repeat(k[None], horizon, axis=0),
                                               stiffness is None)
    return profiles


def episode_rows(task: ContactTask, env: Any, name: str, kind: str, profiles: dict, seed: int,
                 conditions: Sequence[Condition]) -> tuple[list, list]:
    """Run each condition's profile of ``profiles``: one row per episode, and the
    per-step trace (force, stiffness, tip) of the episodes ``task.traced`` keeps."""
    rows, traces = [], []
    for setting, angle, condition in conditions:
        entry = profiles.get((setting, round(angle, 6)))
        if entry is None:
            continue
        profile, goal_used = entry
        show = setting != "goal switch" and task.traced(condition, conditions)
        result = task.run(env, profile, angle, condition, trace=show)
        trace = result.pop("trace", None)
        degrees = round(math.degrees(angle), 3)
        rows.append({**task.label, "method": name, "kind": kind, "seed": seed,
                     "setting": setting, task.angle_column: degrees,
                     **task.condition_columns(condition), "goal_used": goal_used, **result})
        if trace is not None:
            forces, stiffness, path = trace
            for k, (f, s, p) in enumerate(zip(forces, stiffness, path)):
                traces.append({"method": name, "seed": seed, "setting": setting,
                               task.angle_column: degrees, "k": k,
                               "t": (k + 1) * env.policy_dt, task.force_column: f,
                               **{f"K{i}{j}": s[i, j] for i in range(3) for j in range(3)},
                               "x": p[0], "y": p[1], "z": p[2]})
    return rows, traces


def method_trial(seed_seq: np.random.SeedSequence, *, task: ContactTask, spec: str, seed: int,
                 settings: Settings, conditions: list[Condition]) -> tuple[list, list, dict]:
    """Fit ``spec`` on the task's demonstrations of ``seed`` and run it in every
    condition: the episode rows, the traces and the fit time."""
    env = task.make_env()
    times = env.policy_dt * np.arange(env.horizon)
    demos = task.demonstrations(seed, times)
    random_state = int(seed_seq.generate_state(1)[0])
    tic = time.perf_counter()
    policy = make_policy(spec, settings, random_state=random_state).fit(demos)
    fit_s = time.perf_counter() - tic
    profiles = learned_profiles(policy, times, demos, task.demo_angle, conditions,
                                task.rotation)
    rows, traces = episode_rows(task, env, spec, "method", profiles, seed, conditions)
    env.close()
    return rows, traces, {"task": task.name, "method": spec, "seed": seed, "fit_s": fit_s}


def constant_trial(seed_seq: np.random.SeedSequence, *, task: ContactTask, name: str,
                   stiffness: np.ndarray | None, seed: int,
                   conditions: list[Condition]) -> tuple[list, list, dict]:
    """A constant reference ``stiffness`` (None: the task-aligned one, rotated with
    each condition) run in every condition."""
    env = task.make_env()
    profiles = constant_profiles(stiffness, task.aligned, env.horizon, conditions)
    rows, traces = episode_rows(task, env, name, "reference", profiles, seed, conditions)
    env.close()
    return rows, traces, {"task": task.name, "method": name, "seed": seed, "fit_s": 0.0}


def tuning_trial(seed_seq: np.random.SeedSequence, *, task: ContactTask, stiffness: np.ndarray,
                 conditions: Sequence[Any]) -> dict[str, float]:
    """A grid-search candidate: the constant ``stiffness`` in the demonstrated setting
    at each of ``conditions``; its success rate and mean ``task.tuning_measures``."""
    env = task.make_env()
    profile = np.repeat(stiffness[None], env.horizon, axis=0)
    results = [task.run(env, profile, task.demo_angle, c) for c in conditions]
    env.close()
    score = {"success_rate": float(np.mean([r["success"] for r in results]))}
    score.update({m: float(np.mean([r[m] for r in results])) for m in task.tuning_measures})
    return score


def best(task: ContactTask, candidates: list[np.ndarray],
         scores: list[dict]) -> tuple[np.ndarray, dict]:
    """The candidate ranked first by ``task.rank``, and its score."""
    order = max(range(len(candidates)), key=lambda i: task.rank(scores[i]))
    return candidates[order], scores[order]


def by_setting(table: pd.DataFrame, demo_columns: Sequence[str], new_columns: Sequence[str],
               order: Sequence[str]) -> pd.DataFrame:
    """One row per method, in ``order``, of a table aggregated per method and setting
    (with ``success``, ``refused`` and ``goal_used``): the success rate of each setting,
    ``demo_columns`` in the demonstrated setting, ``new_columns`` at the new angles, the
    actions refused and whether the rotated goal was used."""
    wide = table.pivot(index="method", columns="setting", values="success")
    cols = [c for c in ("demonstrated", "new angle", "goal switch") if c in wide.columns]
    wide = wide[cols].add_prefix("success ")
    demo = table[table["setting"] == "demonstrated"].set_index("method")[
        list(demo_columns)].add_suffix(" (demo)")
    new = table[table["setting"] == "new angle"].set_index("method")[list(new_columns)]
    refused = table.groupby("method")["refused"].sum()
    goal = table[table["setting"] == "new angle"].set_index("method")["goal_used"]
    out = wide.join(demo).join(new.add_suffix(" (new angle)")).join(refused).join(
        goal.rename("rotated goal"))
    out = out.reindex([m for m in order if m in out.index])
    return out.reset_index().round(3)
