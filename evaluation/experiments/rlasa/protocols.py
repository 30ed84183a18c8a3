"""The three scoring protocols of the R-LASA SPD benchmark, as pure functions.

All three score a reproduction that starts at a demonstration's first sample
against that demonstration; ``docs/rlasa.md`` gives their sources and the
choices made where the published code leaves room.

RiemannianFlow's (Wang, Saveriano & Abu-Dakka, IEEE Access 2022)
    each of the 1,000 demonstration samples is paired with a generated sample
    by :func:`monotone_pairing` on standardized tangent vectors; the score is
    the mean and the max over the pairs of the Log-Euclidean distance
    (:func:`riemannianflow_score`).
SDS-RM's (Saveriano, Abu-Dakka & Kyrki, RAS 2023)
    every 10th sample plus the last (:func:`sdsrm_indices`, 101 of 1,000), the
    RMSE over them of the tangent-vector error in LASA units, and whether the
    final error is below 10 % and 5 % of the demonstration's initial distance
    to the goal (:func:`sdsrm_score`); statistics over shapes x demonstrations
    with MATLAB's ``std`` (:func:`sdsrm_statistics`). SDS-RM reports the first
    26 shapes (:data:`SDSRM_SHAPES`).
Held-out (this package)
    learn from 3 demonstrations, reproduce from the 4th's start and score it
    with RiemannianFlow's measure, for each of the 4 (:func:`held_out_splits`).
"""

from __future__ import annotations

from importlib import resources

import numpy as np
import pandas as pd
from numpy.typing import ArrayLike, NDArray

from evaluation.experiments.rlasa.cli import PROTOCOLS
from evaluation.experiments.rlasa.dataset import SHAPES
from methods.blends.alignment import as_trajectory as _as_vectors
from methods.blends.alignment import monotone_pairing
from spd_envs import manifold
from spd_envs._validation import positive_int

__all__ = [
    "PROTOCOLS",
    "PUBLISHED_SOURCE",
    "SDSRM_SHAPES",
    "SDSRM_STEP",
    "held_out_splits",
    "monotone_pairing",
    "pairing_scale",
    "published_riemannianflow",
    "riemannianflow_score",
    "sdsrm_indices",
    "sdsrm_score",
    "sdsrm_statistics",
    "wins",
]

#: The shapes SDS-RM reports: the first 26 (no Multi_Models).
SDSRM_SHAPES: tuple[str, ...] = SHAPES[:26]
#: SDS-RM keeps every 10th sample.
SDSRM_STEP = 10
#: Where the published per-shape errors come from.
PUBLISHED_SOURCE = (
    "RiemannianFlow (Wang, Saveriano, Abu-Dakka, IEEE Access 10:114143, 2022), "
    "github.com/WeitaoZC/iflow results/error/error.txt (MIT), models '11_best'"
)
_PUBLISHED_FILE = "riemannianflow_rlasa_spd.csv"


def pairing_scale(vectors: ArrayLike) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Mean and standard deviation of each coordinate, for :func:`monotone_pairing`.

    RiemannianFlow standardizes by the statistics of a shape's 4 x 1000
    demonstration samples (``numpy.std``, i.e. :math:`1/N`).

    Parameters
    ----------
    vectors : array_like, shape (N, d)
        All tangent vectors of the shape's demonstrations.

    Returns
    -------
    mean, std : ndarray, shape (d,)

    Raises
    ------
    ValueError
        If a coordinate is constant (its standard deviation is 0).
    """
    arr = _as_vectors(vectors, "vectors")
    mean, std = arr.mean(axis=0), arr.std(axis=0)
    if np.any(std <= 0):
        raise ValueError(
            f"vectors must vary in every coordinate to be standardized; coordinate(s) "
            f"{np.flatnonzero(std <= 0).tolist()} are constant"
        )
    return mean, std


def riemannianflow_score(
    demo_X: ArrayLike,
    generated_X: ArrayLike,
    demo_tangent: ArrayLike,
    generated_tangent: ArrayLike,
    center: ArrayLike,
    scale: ArrayLike,
) -> dict[str, float]:
    """RiemannianFlow's error of one reproduction.

    .. math:: e_i = d_{LE}(X_i, \\hat X_{p_i}), \\qquad
              \\bar e = \\frac1n \\sum_i e_i, \\qquad e_{max} = \\max_i e_i

    with :math:`p` the :func:`monotone_pairing` of the standardized tangent
    vectors :math:`(v - c) / s`. A shape's score is the mean and max over its
    4 x 1000 pairs (the mean of the per-demonstration means, as all have
    1,000 samples).

    Parameters
    ----------
    demo_X : array_like, shape (n, m, m)
    generated_X : array_like, shape (n_gen, m, m)
    demo_tangent : array_like, shape (n, d)
    generated_tangent : array_like, shape (n_gen, d)
        Tangent coordinates of the same samples (at the goal).
    center, scale : array_like, shape (d,)
        From :func:`pairing_scale`.

    Returns
    -------
    dict
        ``mean_log_euclidean``, ``max_log_euclidean``, ``n_generated``.
    """
    demo_X = np.asarray(demo_X, dtype=np.float64)
    generated_X = np.asarray(generated_X, dtype=np.float64)
    center = np.asarray(center, dtype=np.float64)
    scale = np.asarray(scale, dtype=np.float64)
    for name, arr, ref in (("demo_tangent", demo_tangent, demo_X),
                           ("generated_tangent", generated_tangent, generated_X)):
        if np.shape(arr)[0] != ref.shape[0]:
            raise ValueError(
                f"{name} must have one vector per matrix ({ref.shape[0]}); "
                f"found {np.shape(arr)[0]}"
            )
    pairs = monotone_pairing(
        (np.asarray(generated_tangent) - center) / scale,
        (np.asarray(demo_tangent) - center) / scale,
    )
    errors = manifold.log_euclidean(demo_X, generated_X[pairs])
    return {
        "mean_log_euclidean": float(errors.mean()),
        "max_log_euclidean": float(errors.max()),
        "n_generated": int(generated_X.shape[0]),
    }


def sdsrm_indices(n: int, step: int = SDSRM_STEP) -> NDArray[np.intp]:
    """SDS-RM's samples: every ``step``-th from 0, plus the last (0, 10, ..., 990, 999).

    MATLAB's ``[1:step:N N]``, 0-based; for ``n = 1000`` there are 101.
    """
    n = positive_int(n, "n", minimum=2)
    step = positive_int(step, "step")
    return np.r_[np.arange(0, n, step), n - 1].astype(np.intp)


def sdsrm_score(
    demo_tangent: ArrayLike, generated_tangent: ArrayLike, step: int = SDSRM_STEP
) -> dict[str, float | bool]:
    """SDS-RM's error and convergence of one reproduction on the demonstration's grid.

    With :math:`I` = :func:`sdsrm_indices` and :math:`\\epsilon_i = \\|v_i - \\hat
    v_i\\|` the tangent-vector error at the goal (LASA units, equal to 100
    times the Log-Euclidean distance on R-LASA):

    .. math:: RMSE = \\sqrt{\\frac{1}{|I|} \\sum_{i \\in I} \\epsilon_i^2}, \\qquad
              \\text{converged}_{q} = \\epsilon_{n-1} < q\\, \\|v_0 - v_{n-1}\\|

    for :math:`q` = 0.1 and 0.05. The first point is included (its error is
    zero for a method that starts at the demonstration's start).

    Parameters
    ----------
    demo_tangent, generated_tangent : array_like, shape (n, d)
        Tangent vectors at the same n times.

    Returns
    -------
    dict
        ``rmse``, ``final_error``, ``initial_distance``, ``converged_10``, ``converged_5``.
    """
    demo = _as_vectors(demo_tangent, "demo_tangent")
    gen = _as_vectors(generated_tangent, "generated_tangent")
    if gen.shape != demo.shape:
        raise ValueError(
            f"generated_tangent must be on the demonstration's grid, shape {demo.shape}; "
            f"found {gen.shape}"
        )
    idx = sdsrm_indices(demo.shape[0], step)
    errors = np.linalg.norm(demo[idx] - gen[idx], axis=1)
    initial = float(np.linalg.norm(demo[idx[0]] - demo[idx[-1]]))
    final = float(errors[-1])
    return {
        "rmse": float(np.sqrt(np.mean(errors**2))),
        "final_error": final,
        "initial_distance": initial,
        "converged_10": bool(final < 0.1 * initial),
        "converged_5": bool(final < 0.05 * initial),
    }


def sdsrm_statistics(values: ArrayLike) -> dict[str, float]:
    """``mean``, ``min``, ``max`` and ``std`` as SDS-RM prints them (MATLAB ``std``: 1/(N-1))."""
    arr = np.asarray(values, dtype=np.float64).ravel()
    if arr.size == 0:
        raise ValueError("values must hold at least one number; found none")
    return {
        "mean": float(arr.mean()),
        "min": float(arr.min()),
        "max": float(arr.max()),
        "std": float(arr.std(ddof=1)) if arr.size > 1 else 0.0,
    }


def held_out_splits(n_demos: int) -> list[tuple[list[int], int]]:
    """``(train, test)`` for each demonstration held out in turn: all rotations."""
    n_demos = positive_int(n_demos, "n_demos", minimum=2, remedy="one is held out for testing")
    return [([j for j in range(n_demos) if j != k], k) for k in range(n_demos)]


def published_riemannianflow() -> pd.DataFrame:
    """RiemannianFlow's published per-shape errors, shipped with the package.

    Returns
    -------
    pandas.DataFrame
        ``shape``, ``avg_log_euclidean``, ``max_log_euclidean``, one row per
        shape in the order of :data:`evaluation.experiments.rlasa.dataset.SHAPES`. Source:
        :data:`PUBLISHED_SOURCE` (also in the file's header).
    """
    path = resources.files("evaluation").joinpath("data", _PUBLISHED_FILE)
    with path.open("r", encoding="utf-8") as fh:
        table = pd.read_csv(fh, comment="#")
    return table.set_index("shape").loc[list(SHAPES)].reset_index()


def wins(ours: ArrayLike, published: ArrayLike) -> int:
    """Number of shapes where our error is strictly below the published one."""
    a = np.asarray(ours, dtype=np.float64)
    b = np.asarray(published, dtype=np.float64)
    if a.shape != b.shape:
        raise ValueError(f"ours and published must have the same shape; found {a.shape}, {b.shape}")
    return int(np.sum(a < b))
