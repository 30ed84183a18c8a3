"""Error tables between SPD profiles: per-time distances and their summary.

Column names say exactly what is measured: ``log_euclidean_distance`` is
:math:`\\|\\mathrm{logm} A - \\mathrm{logm} B\\|_F` (not squared),
``jbld_divergence`` is the Jensen-Bregman LogDet divergence itself (not its
square root, which pyRiemann calls ``distance_logdet``), and
``affine_invariant_distance`` is :math:`\\|\\mathrm{logm}(A^{-1/2} B A^{-1/2})\\|_F`.
All three come from :mod:`spd_envs.manifold` (docs/conventions.md, "Distances").
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import NamedTuple

import numpy as np
import pandas as pd
from numpy.typing import ArrayLike

from spd_envs import manifold

__all__ = ["METRIC_COLUMNS", "SUMMARY_STATISTICS", "ErrorTable", "error_table", "summary_columns"]

#: Metric name -> column of the per-time table.
METRIC_COLUMNS: dict[str, str] = {
    "log_euclidean": "log_euclidean_distance",
    "jbld": "jbld_divergence",
    "affine_invariant": "affine_invariant_distance",
}

#: Statistics of the summary table, in column order.
SUMMARY_STATISTICS: tuple[str, ...] = ("mean", "max", "final")


class ErrorTable(NamedTuple):
    """The two tables of :func:`error_table`.

    Attributes
    ----------
    per_time : pandas.DataFrame
        One row per sample: ``step``, ``time`` (when given) and one column per
        metric (see :data:`METRIC_COLUMNS`).
    summary : pandas.DataFrame
        One row; columns ``<metric column>_<statistic>`` for the statistics
        ``mean``, ``max`` and ``final`` (the last sample), e.g.
        ``log_euclidean_distance_mean``, ``jbld_divergence_final``.
    """

    per_time: pd.DataFrame
    summary: pd.DataFrame


def summary_columns(metrics: Sequence[str] = ("log_euclidean", "jbld")) -> list[str]:
    """Column names of the summary table of :func:`error_table` for ``metrics``."""
    return [f"{METRIC_COLUMNS[m]}_{s}" for m in metrics for s in SUMMARY_STATISTICS]


def error_table(
    reference: ArrayLike,
    estimate: ArrayLike,
    metrics: Sequence[str] = ("log_euclidean", "jbld"),
    *,
    t: ArrayLike | None = None,
) -> ErrorTable:
    """Per-time and summary errors of an SPD profile against a reference.

    For each sample :math:`l` and metric :math:`d`, the per-time error is
    :math:`e_l = d(\\hat X_l, X_l)`; the summary gives
    :math:`\\frac{1}{T}\\sum_l e_l`, :math:`\\max_l e_l` and :math:`e_T`.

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

    Returns
    -------
    ErrorTable
        ``(per_time, summary)`` DataFrames.

    Raises
    ------
    ValueError
        On an unknown or repeated metric, shapes that do not match, an empty
        profile, or samples that are not SPD (raised by :mod:`spd_envs.manifold`).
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
    for m in metrics:
        columns[METRIC_COLUMNS[m]] = np.broadcast_to(
            manifold.distance(est, ref, metric=m), est.shape[:1]
        ).copy()
    per_time = pd.DataFrame(columns)
    summary = {}
    for m in metrics:
        values = per_time[METRIC_COLUMNS[m]].to_numpy()
        summary[f"{METRIC_COLUMNS[m]}_mean"] = float(values.mean())
        summary[f"{METRIC_COLUMNS[m]}_max"] = float(values.max())
        summary[f"{METRIC_COLUMNS[m]}_final"] = float(values[-1])
    return ErrorTable(per_time, pd.DataFrame([summary]))
