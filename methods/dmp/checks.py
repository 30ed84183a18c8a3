"""Checks shared by every DMP of the package: SPD-DMP and the coordinate DMPs.

:class:`methods.SPDDMP` and :class:`methods.dmp.coordinate.CoordinateDMP`
take the same gains, the same goal, start, ``tau`` and ``goal_switch``
arguments and integrate with the same semi-implicit Euler step, so they
validate them, and warn about an unstable step, with the functions here.
"""

from __future__ import annotations

import math
import os
import sys
import warnings
from typing import Any, NamedTuple

import numpy as np
from numpy.typing import ArrayLike, NDArray

from methods.dmp import numerics as nx
from spd_envs._validation import positive_float, positive_int
from spd_envs.demonstration import check_times
from spd_envs.manifold import check_spd

__all__ = [
    "Rollout",
    "check_matrix",
    "dmp_gains",
    "online_arguments",
    "parse_switch",
    "rollout_arguments",
    "run_tau",
    "warn_if_unstable",
]

_PACKAGE = os.path.dirname(os.path.abspath(__file__))


def dmp_gains(policy: Any) -> tuple[int, float, float, float, float, float]:
    """Validated ``(n_basis, alpha_z, beta_z, alpha_x, alpha_g, regularization)`` of a DMP.

    Read from the attributes of the same names; ``beta_z = alpha_z / 4``
    (critical damping) when ``policy.beta_z`` is None.

    Raises
    ------
    ValueError
        Naming the first invalid one: ``n_basis`` not an integer >= 2, a gain
        not a positive finite number, ``regularization`` negative.
    """
    n_basis = positive_int(policy.n_basis, "n_basis", minimum=2)
    alpha_z = positive_float(policy.alpha_z, "alpha_z")
    beta_z = alpha_z / 4.0 if policy.beta_z is None else positive_float(policy.beta_z, "beta_z")
    alpha_x = positive_float(policy.alpha_x, "alpha_x")
    alpha_g = positive_float(policy.alpha_g, "alpha_g")
    reg = positive_float(policy.regularization, "regularization", allow_zero=True)
    return n_basis, alpha_z, beta_z, alpha_x, alpha_g, reg


def check_matrix(value: ArrayLike, name: str, m: int, *, batch: bool) -> NDArray[np.float64]:
    """``value`` as an SPD ``(m, m)`` matrix, or a batch ``(B, m, m)`` when ``batch``.

    Raises
    ------
    ValueError
        On another shape (the message names the demonstrations' size) or a
        matrix that is not SPD (:func:`spd_envs.manifold.check_spd`).
    """
    shape = np.shape(value)
    ok = shape[-2:] == (m, m) and (len(shape) == 2 or (batch and len(shape) == 3))
    if not ok:
        expected = f"({m}, {m}) or (B, {m}, {m})" if batch else f"({m}, {m})"
        raise ValueError(
            f"{name} must have shape {expected}, matching the {m}x{m} demonstrations; "
            f"found shape {shape}"
        )
    return check_spd(value, name)


def run_tau(tau: float | None, default: float) -> float:
    """The time constant of a rollout: ``default`` (the fitted ``tau_``) or a positive ``tau``."""
    return default if tau is None else positive_float(tau, "tau")


def warn_if_unstable(step: float, alpha_z: float, beta_z: float) -> None:
    """Warn when ``step = dt / tau`` exceeds :func:`~methods.dmp.numerics.max_stable_step`.

    The warning names the first caller outside this package (the user's
    line), however many of the package's methods lie between.
    """
    bound = nx.max_stable_step(alpha_z, beta_z)
    if step > bound:
        frame, level = sys._getframe(1), 2
        while frame is not None and frame.f_code.co_filename.startswith(_PACKAGE):
            frame, level = frame.f_back, level + 1
        warnings.warn(
            f"dt / tau = {step:.3g} exceeds {bound:.3g}, the largest step for which the "
            f"Euler integration is stable with alpha_z={alpha_z:g}, beta_z={beta_z:g}: "
            "errors grow along the movement; use at least "
            f"{math.ceil(1.0 / bound) + 1} samples per tau, a larger tau or a smaller "
            "alpha_z",
            nx.StepSizeWarning,
            stacklevel=level,
        )


def parse_switch(goal_switch: Any, m: int) -> tuple[float, NDArray[np.float64]]:
    """``(t_switch, new_goal)`` of a ``goal_switch`` argument, validated.

    ``new_goal`` is an SPD ``(m, m)`` matrix or a batch ``(B, m, m)``.

    Raises
    ------
    ValueError
        When ``goal_switch`` is not a pair, ``t_switch`` is not a finite
        time, or ``new_goal`` is not SPD of the demonstrations' size.
    """
    try:
        t_switch, new_goal = goal_switch
    except (TypeError, ValueError):
        raise ValueError(
            "goal_switch must be a pair (t_switch, new_goal); found "
            f"{type(goal_switch).__name__}"
        ) from None
    try:
        t_switch = float(t_switch)
    except (TypeError, ValueError):
        t_switch = float("nan")
    if not math.isfinite(t_switch):
        raise ValueError(f"goal_switch[0] (t_switch) must be a finite time; found {t_switch}")
    return t_switch, check_matrix(new_goal, "goal_switch[1] (new_goal)", m, batch=True)


class Rollout(NamedTuple):
    """The validated arguments of a DMP's ``reproduce``."""

    #: The time grid, shape (T,).
    grid: NDArray[np.float64]
    #: The steps dt_l / tau of the grid, shape (T - 1,).
    steps: NDArray[np.float64]
    #: The time constant of the rollout.
    tau: float
    #: The SPD goal, (m, m) or (B, m, m).
    goal: NDArray[np.float64]
    #: The SPD start, (m, m) or (B, m, m).
    start: NDArray[np.float64]
    #: ``(t_switch, new_goal)`` or None.
    switch: tuple[float, NDArray[np.float64]] | None
    #: The broadcast batch shape of goal, start and new goal: () or (B,).
    batch: tuple[int, ...]


def rollout_arguments(
    t: ArrayLike | None,
    goal: ArrayLike | None,
    goal_switch: Any,
    start: ArrayLike | None,
    tau: float | None,
    *,
    fitted: tuple[NDArray[np.float64], float, NDArray[np.float64], NDArray[np.float64]],
    m: int,
    gains: tuple[float, float],
) -> Rollout:
    """Validate the arguments of ``reproduce`` and warn about an unstable step.

    ``fitted`` is the DMP's ``(t_, tau_, goal_, start_)``, the defaults;
    without ``t`` the grid is ``t_`` stretched by ``tau / tau_``;
    ``gains`` is ``(alpha_z, beta_z)`` (:func:`warn_if_unstable`).

    Raises
    ------
    ValueError
        On a ``t``, ``tau``, ``goal``, ``start`` or ``goal_switch`` that is
        invalid, checked in that order, or batches of different sizes.
    """
    t_fit, tau_fit, goal_fit, start_fit = fitted
    tau_run = run_tau(tau, tau_fit)
    if t is None:
        grid = t_fit[0] + (t_fit - t_fit[0]) * (tau_run / tau_fit)
    else:
        grid = check_times(t, "t")
    goal_x = goal_fit if goal is None else check_matrix(goal, "goal", m, batch=True)
    start_x = start_fit if start is None else check_matrix(start, "start", m, batch=True)
    switch = None if goal_switch is None else parse_switch(goal_switch, m)
    batches = [a.shape[:-2] for a in (goal_x, start_x) + ((switch[1],) if switch else ())]
    try:
        batch = np.broadcast_shapes(*batches)
    except ValueError:
        raise ValueError(
            f"goal, start and the new goal must have the same batch size B; found "
            f"batch shapes {batches}"
        ) from None
    steps = np.diff(grid) / tau_run
    if steps.size:
        warn_if_unstable(float(steps.max()), *gains)
    return Rollout(grid, steps, tau_run, goal_x, start_x, switch, batch)


def online_arguments(
    dt: float,
    goal: ArrayLike | None,
    start: ArrayLike | None,
    tau: float | None,
    *,
    fitted: tuple[float, NDArray[np.float64], NDArray[np.float64]],
    m: int,
    gains: tuple[float, float],
) -> tuple[float, float, NDArray[np.float64], NDArray[np.float64]]:
    """Validated ``(dt, tau, goal, start)`` of a DMP's ``reset``; warn about an unstable step.

    ``fitted`` is the DMP's ``(tau_, goal_, start_)``, the defaults; goal and
    start are single ``(m, m)`` matrices; ``gains`` is ``(alpha_z, beta_z)``.

    Raises
    ------
    ValueError
        On a ``dt``, ``tau``, ``goal`` or ``start`` that is invalid, checked in
        that order.
    """
    tau_fit, goal_fit, start_fit = fitted
    dt = positive_float(dt, "dt")
    tau_run = run_tau(tau, tau_fit)
    goal_x = goal_fit if goal is None else check_matrix(goal, "goal", m, batch=False)
    start_x = start_fit if start is None else check_matrix(start, "start", m, batch=False)
    warn_if_unstable(dt / tau_run, *gains)
    return dt, tau_run, goal_x, start_x
