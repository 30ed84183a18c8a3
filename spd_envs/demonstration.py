"""A validated record of one demonstrated SPD-valued skill."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import ArrayLike, NDArray

from spd_envs._validation import real_array
from spd_envs.manifold import check_spd

if TYPE_CHECKING:
    import pandas as pd

__all__ = ["Demonstration", "check_times"]


def check_times(t: ArrayLike, name: str = "t") -> NDArray[np.float64]:
    """Validate a time grid: shape ``(T,)`` with ``T >= 1``, finite, strictly increasing.

    Returns
    -------
    ndarray, shape (T,)
        The times as float64.

    Raises
    ------
    ValueError
        Naming ``name`` and the first offending sample.
    """
    try:
        arr = real_array(t, name, finite=False, copy=False)
    except ValueError as exc:
        if "complex" in str(exc):
            raise
        raise ValueError(f"{name} must be a 1-d array of times; found {t!r}") from None
    if arr.ndim != 1 or arr.size == 0:
        raise ValueError(f"{name} must have shape (T,) with T >= 1; found shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must be finite; found NaN or inf")
    steps = np.diff(arr)
    if np.any(steps <= 0):
        k = int(np.flatnonzero(steps <= 0)[0])
        raise ValueError(
            f"{name} must be strictly increasing; {name}[{k + 1}] = {arr[k + 1]:g} <= "
            f"{name}[{k}] = {arr[k]:g}"
        )
    return arr


def _optional_series(
    value: ArrayLike | None, name: str, n_samples: int
) -> NDArray[np.float64] | None:
    if value is None:
        return None
    arr = real_array(value, name, finite=False, copy=False)
    if arr.ndim == 1:
        arr = arr[:, None]
    if arr.ndim != 2 or arr.shape[0] != n_samples:
        raise ValueError(
            f"{name} must have shape (T, d) with T = {n_samples} samples, like t; "
            f"found shape {np.shape(value)}"
        )
    if not np.all(np.isfinite(arr)):
        row = int(np.flatnonzero(~np.all(np.isfinite(arr), axis=1))[0])
        raise ValueError(f"{name} must be finite; found NaN or inf at sample {row}")
    return arr


@dataclass(frozen=True, eq=False)
class Demonstration:
    """Times and SPD samples of one demonstration, optionally with the motion.

    Parameters
    ----------
    t : array_like, shape (T,)
        Strictly increasing, finite sample times in seconds.
    X : array_like, shape (T, m, m)
        SPD samples (stiffness, damping, manipulability...).
    positions, velocities, forces : array_like, shape (T, d), optional
        The motion recorded with the samples (for instance the mass of the
        mass-spring-damper and the external force acting on it).

    Raises
    ------
    ValueError
        On non-increasing or non-finite times, a sample that is not SPD (its
        index is given), or optional arrays of the wrong length.
    """

    t: NDArray[np.float64]
    X: NDArray[np.float64]
    positions: NDArray[np.float64] | None = None
    velocities: NDArray[np.float64] | None = None
    forces: NDArray[np.float64] | None = None
    meta: dict = field(default_factory=dict)

    def __post_init__(self) -> None:
        t = check_times(self.t, "t")
        X = real_array(self.X, "X", finite=False, copy=False)
        if X.ndim != 3:
            raise ValueError(f"X must have shape (T, m, m); found shape {X.shape}")
        if X.shape[0] != t.size:
            raise ValueError(
                f"X must hold one matrix per time: t has {t.size} samples, X has {X.shape[0]}"
            )
        X = check_spd(X, "X")
        object.__setattr__(self, "t", t)
        object.__setattr__(self, "X", X)
        for name in ("positions", "velocities", "forces"):
            object.__setattr__(self, name, _optional_series(getattr(self, name), name, t.size))
        for arr in (self.t, self.X, self.positions, self.velocities, self.forces):
            if arr is not None:
                arr.flags.writeable = False

    @property
    def n_samples(self) -> int:
        """Number of samples T."""
        return int(self.t.size)

    @property
    def dim(self) -> int:
        """Matrix size m."""
        return int(self.X.shape[-1])

    @property
    def duration(self) -> float:
        """``t[-1] - t[0]`` in seconds."""
        return float(self.t[-1] - self.t[0])

    def to_frame(self) -> pd.DataFrame:
        """Tidy table, one row per sample.

        Columns: ``t``; ``X_ij`` for the upper triangle ``i <= j`` (0-based);
        then ``position_k``, ``velocity_k``, ``force_k`` where recorded.
        """
        import pandas as pd  # here, not at module level: it is half of `import spd_envs`

        columns: dict[str, NDArray[np.float64]] = {"t": self.t}
        rows, cols = np.triu_indices(self.dim)
        for i, j in zip(rows, cols):
            columns[f"X_{i}{j}"] = self.X[:, i, j]
        for label, arr in (
            ("position", self.positions),
            ("velocity", self.velocities),
            ("force", self.forces),
        ):
            if arr is not None:
                for k in range(arr.shape[1]):
                    columns[f"{label}_{k}"] = arr[:, k]
        return pd.DataFrame(columns)
