"""Error tables between SPD profiles: per-time distances and their summary.

Column names say exactly what is measured: ``log_euclidean_distance`` is
:math:`\\|\\mathrm{logm} A - \\mathrm{logm} B\\|_F` (not squared),
``jbld_divergence`` is the Jensen-Bregman LogDet divergence itself (not its
square root, which pyRiemann calls ``distance_logdet``), and
``affine_invariant_distance`` is :math:`\\|\\mathrm{logm}(A^{-1/2} B A^{-1/2})\\|_F`.
All three come from :mod:`spd_envs.manifold` (docs/conventions.md, "Distances").

Profiles of methods that may leave the SPD cone (the entry-wise DMP) are
assessed too: a sample that is not SPD (an eigenvalue :math:`\\le 0`, or not
finite) has NaN distances and is counted in ``non_spd_fraction``; it never
raises. Every summary also gives ``min_eigenvalue`` and ``swelling``
(:data:`MANIFOLD_COLUMNS`).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import NamedTuple

import numpy as np
import pandas as pd
from numpy.typing import ArrayLike, NDArray

from spd_envs import manifold

__all__ = [
    "MANIFOLD_COLUMNS",
    "METRIC_COLUMNS",
    "SUMMARY_STATISTICS",
    "ErrorTable",
    "error_table",
    "log_det",
    "manifold_summary",
    "min_eigenvalues",
    "summary_columns",
]

#: Metric name -> column of the per-time table.
METRIC_COLUMNS: dict[str, str] = {
    "log_euclidean": "log_euclidean_distance",
    "jbld": "jbld_divergence",
    "affine_invariant": "affine_invariant_distance",
}

#: Statistics of the summary table, in column order.
SUMMARY_STATISTICS: tuple[str, ...] = ("mean", "max", "final")

#: Summary columns about the cone, after the distance columns.
MANIFOLD_COLUMNS: tuple[str, ...] = ("non_spd_fraction", "min_eigenvalue", "swelling")


class ErrorTable(NamedTuple):
    """The two tables of :func:`error_table`.

    Attributes
    ----------
    per_time : pandas.DataFrame
        One row per sample: ``step``, ``time`` (when given), one column per
        metric (see :data:`METRIC_COLUMNS`; NaN for a sample that is not SPD)
        and ``min_eigenvalue``.
    summary : pandas.DataFrame
        One row; columns ``<metric column>_<statistic>`` for the statistics
        ``mean``, ``max`` (over the SPD samples) and ``final`` (the last
        sample, NaN when it is not SPD), e.g. ``log_euclidean_distance_mean``,
        ``jbld_divergence_final``; then ``non_spd_fraction``,
        ``min_eigenvalue`` and ``swelling`` (see :func:`manifold_summary`).
    """

    per_time: pd.DataFrame
    summary: pd.DataFrame


def summary_columns(metrics: Sequence[str] = ("log_euclidean", "jbld")) -> list[str]:
    """Distance columns of the summary table of :func:`error_table` for ``metrics``.

    The summary has :data:`MANIFOLD_COLUMNS` after them.
    """
    return [f"{METRIC_COLUMNS[m]}_{s}" for m in metrics for s in SUMMARY_STATISTICS]


def min_eigenvalues(x: ArrayLike) -> NDArray[np.float64]:
    """Smallest eigenvalue of the symmetric part of each matrix; NaN if not finite.

    Parameters
    ----------
    x : array_like, shape (..., m, m)

    Returns
    -------
    ndarray, shape (...)
    """
    arr = np.asarray(x, dtype=np.float64)
    finite = np.all(np.isfinite(arr), axis=(-2, -1))
    safe = np.where(finite[..., None, None], arr, 0.0)
    w = np.linalg.eigvalsh(0.5 * (safe + np.swapaxes(safe, -1, -2)))[..., 0]
    return np.where(finite, w, np.nan)


def log_det(x: ArrayLike) -> NDArray[np.float64]:
    """:math:`\\log \\det X` of each matrix; NaN where it is not SPD."""
    arr = np.asarray(x, dtype=np.float64)
    spd = np.asarray(manifold.is_spd(arr))
    safe = np.where(spd[..., None, None], arr, np.eye(arr.shape[-1]))
    return np.where(spd, np.linalg.slogdet(safe)[1], np.nan)


def manifold_summary(
    estimate: ArrayLike, start: ArrayLike, goal: ArrayLike
) -> dict[str, float]:
    """How a profile sits in the SPD cone: ``non_spd_fraction``, ``min_eigenvalue``, ``swelling``.

    .. math::

        \\text{non\\_spd\\_fraction} = \\frac{1}{T} \\#\\{l : X_l \\notin \\mathcal{S}_{++}\\},
        \\qquad
        \\text{min\\_eigenvalue} = \\min_l \\lambda_{min}(X_l),

        \\text{swelling} = \\max_{l : X_l \\in \\mathcal{S}_{++}} \\log\\det X_l
            - \\max(\\log\\det X_{start}, \\log\\det X_{goal}),

    where a sample is not SPD when it is not finite, not symmetric or has an
    eigenvalue :math:`\\le 0`. A swelling > 0 means the determinant (the
    volume of the ellipsoid) rose above both ends, as Euclidean
    interpolation of SPD matrices does; NaN when no sample is SPD.

    Parameters
    ----------
    estimate : array_like, shape (T, m, m)
    start, goal : array_like, shape (m, m)
        SPD end points.

    Returns
    -------
    dict of str to float
    """
    est = np.asarray(estimate, dtype=np.float64)
    spd = np.asarray(manifold.is_spd(est)).reshape(-1)
    lam = min_eigenvalues(est)
    ends = log_det(np.stack([manifold.check_spd(start, "start"),
                             manifold.check_spd(goal, "goal")]))
    dets = log_det(est[spd])
    return {
        "non_spd_fraction": float(1.0 - spd.mean()),
        "min_eigenvalue": float(np.min(lam)) if np.all(np.isfinite(lam)) else float("nan"),
        "swelling": float(dets.max() - ends.max()) if dets.size else float("nan"),
    }


def error_table(
    reference: ArrayLike,
    estimate: ArrayLike,
    metrics: Sequence[str] = ("log_euclidean", "jbld"),
    *,
    t: ArrayLike | None = None,
    start: ArrayLike | None = None,
    goal: ArrayLike | None = None,
) -> ErrorTable:
    """Per-time and summary errors of an SPD profile against a reference.

    For each sample :math:`l` and metric :math:`d`, the per-time error is
    :math:`e_l = d(\\hat X_l, X_l)`; the summary gives
    :math:`\\frac{1}{T}\\sum_l e_l`, :math:`\\max_l e_l` and :math:`e_T`, the
    first two over the samples :math:`\\hat X_l` that are SPD (the others
    have NaN errors), and the columns of :func:`manifold_summary`.

    Parameters
    ----------
    reference : array_like, shape (T, m, m) or (m, m)
        The reference profile (the demonstration), or one matrix (a goal) that
        every sample of ``estimate`` is compared with.
    estimate : array_like, shape (T, m, m)
        The profile to assess.
    metrics : sequence of {"log_euclidean", "jbld", "affine_invariant"}
        Which errors to compute, in column order.
    t : array_like, shape (T,), optional
        Sample times, written to a ``time`` column.
    start, goal : array_like, shape (m, m), optional
        End points of ``swelling``: by default the reference's first and last
        samples, or for a one-matrix reference, ``estimate[0]`` (when SPD,
        else the reference) and the reference.

    Returns
    -------
    ErrorTable
        ``(per_time, summary)`` DataFrames.

    Raises
    ------
    ValueError
        On an unknown or repeated metric, shapes that do not match, an empty
        profile, or a reference that is not SPD (raised by
        :mod:`spd_envs.manifold`). Samples of ``estimate`` that are not SPD
        never raise.
    """
    metrics = tuple(metrics)
    unknown = [m for m in metrics if m not in METRIC_COLUMNS]
    if not metrics or unknown or len(set(metrics)) != len(metrics):
        raise ValueError(
            f"metrics must be a non-empty sequence of distinct names from "
            f"{sorted(METRIC_COLUMNS)}; found {list(metrics)!r}"
        )
    est = np.asarray(estimate, dtype=np.float64)
    ref = np.asarray(reference, dtype=np.float64)
    if est.ndim != 3 or est.shape[0] == 0 or est.shape[1] != est.shape[2]:
        raise ValueError(
            f"estimate must have shape (T, m, m) with T >= 1; found shape {est.shape}"
        )
    if ref.shape != est.shape and ref.shape != est.shape[1:]:
        raise ValueError(
            f"reference must have shape {est.shape} (a profile like estimate) or "
            f"{est.shape[1:]} (one matrix); found shape {ref.shape}"
        )
    columns: dict[str, np.ndarray] = {"step": np.arange(est.shape[0])}
    if t is not None:
        times = np.asarray(t, dtype=np.float64)
        if times.shape != (est.shape[0],):
            raise ValueError(
                f"t must have shape ({est.shape[0]},), one time per sample of estimate; "
                f"found shape {times.shape}"
            )
        columns["time"] = times
    ref = manifold.check_spd(ref, "reference")
    spd = np.asarray(manifold.is_spd(est)).reshape(-1)
    for m in metrics:
        values = np.full(est.shape[0], np.nan)
        if spd.any():
            paired = ref[spd] if ref.ndim == 3 else ref
            values[spd] = manifold.distance(est[spd], paired, metric=m)
        columns[METRIC_COLUMNS[m]] = values
    columns["min_eigenvalue"] = min_eigenvalues(est)
    per_time = pd.DataFrame(columns)
    summary = {}
    for m in metrics:
        values = per_time[METRIC_COLUMNS[m]].to_numpy()[spd]
        empty = values.size == 0
        summary[f"{METRIC_COLUMNS[m]}_mean"] = float("nan") if empty else float(values.mean())
        summary[f"{METRIC_COLUMNS[m]}_max"] = float("nan") if empty else float(values.max())
        summary[f"{METRIC_COLUMNS[m]}_final"] = float(per_time[METRIC_COLUMNS[m]].iloc[-1])
    if ref.ndim == 3:
        start = ref[0] if start is None else start
        goal = ref[-1] if goal is None else goal
    else:
        start = (est[0] if spd[0] else ref) if start is None else start
        goal = ref if goal is None else goal
    summary.update(manifold_summary(est, start, goal))
    return ErrorTable(per_time, pd.DataFrame([summary]))
