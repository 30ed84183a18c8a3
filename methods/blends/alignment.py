"""Comparing and re-timing trajectories of tangent vectors that differ in timing.

Two demonstrations of one skill rarely keep the same pace, so a sample-by-sample
distance mixes how far apart their paths are with when each gets there. Two
tools tolerate timing:

- :func:`monotone_pairing` and :func:`time_tolerant_error`: each sample of a
  target is paired with the nearest sample of a candidate, the pairs moving
  forward only and the candidate at most about twice as late as the target
  (RiemannianFlow's pairing; Wang, Saveriano & Abu-Dakka, IEEE Access 2022);
- :func:`dtw_path` and :func:`retime`: dynamic time warping (Sakoe & Chiba,
  IEEE TASSP 1978), used to give a curve the timing of a reference.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from spd_envs._validation import positive_int, real_array

__all__ = [
    "as_trajectory",
    "dtw_path",
    "monotone_pairing",
    "retime",
    "retime_many",
    "time_tolerant_error",
]


def as_trajectory(value: ArrayLike, name: str) -> NDArray[np.float64]:
    """``value`` as a finite float array of shape ``(T, d)``, ``T >= 1``."""
    arr = real_array(value, name)
    if arr.ndim != 2 or arr.shape[0] == 0:
        raise ValueError(f"{name} must have shape (T, d) with T >= 1; found shape {arr.shape}")
    return arr


def monotone_pairing(generated: ArrayLike, demonstration: ArrayLike) -> NDArray[np.intp]:
    """RiemannianFlow's pairing of demonstration samples with generated ones.

    Sample 0 pairs with generated sample 0. Sample :math:`i \\ge 1` pairs with
    the generated sample nearest to it (Euclidean distance; the first one on
    ties) among the indices :math:`j` with

    .. math:: p_{i-1} \\le j < \\min\\big(N (i + 1),\\; n_{gen} - (n - i - 1)\\big),

    :math:`p_{i-1}` the previous match, :math:`n` the demonstration's length
    and :math:`N = \\lfloor n_{gen} / n \\rfloor + 1` if :math:`n_{gen} > n`,
    else :math:`\\lfloor n / n_{gen} \\rfloor + 1`. The matches never go back
    and leave room for the samples still to pair.

    Parameters
    ----------
    generated : array_like, shape (n_gen, d)
        Standardized tangent vectors of the reproduction (for R-LASA see
        :func:`evaluation.rlasa_protocols.pairing_scale`).
    demonstration : array_like, shape (n, d)
        Standardized tangent vectors of the demonstration.

    Returns
    -------
    ndarray of int, shape (n,)
        Non-decreasing indices into ``generated``.

    Raises
    ------
    ValueError
        On mismatched dimensions, or ``n_gen < n - 1`` (the window of sample 1
        would be empty).
    """
    gen = as_trajectory(generated, "generated")
    demo = as_trajectory(demonstration, "demonstration")
    if gen.shape[1] != demo.shape[1]:
        raise ValueError(
            f"generated and demonstration must have the same dimension; found "
            f"{gen.shape[1]} and {demo.shape[1]}"
        )
    n_gen, n = gen.shape[0], demo.shape[0]
    if n_gen < n - 1:
        raise ValueError(
            f"generated must have at least n - 1 = {n - 1} samples for the monotone "
            f"pairing; found {n_gen} (hold a converged rollout at its last state)"
        )
    factor = n_gen // n + 1 if n_gen > n else n // n_gen + 1
    return _greedy_pairing(demo, gen, factor)


#: Rows of the distance matrix computed per block by :func:`_greedy_pairing`.
_BLOCK = 32


def _distances(y: NDArray[np.float64], c: NDArray[np.float64]) -> NDArray[np.float64]:
    """Euclidean distances ``|y_i - c_j|``, shape (len(y), len(c)).

    Summed coordinate by coordinate in the order of ``np.linalg.norm`` over the
    last axis, so every entry is bit-for-bit the norm of ``c[j] - y[i]``.
    """
    total = np.square(c[None, :, 0] - y[:, None, 0])
    for k in range(1, y.shape[1]):
        total += np.square(c[None, :, k] - y[:, None, k])
    return np.sqrt(total, out=total)


def _greedy_pairing(
    demo: NDArray[np.float64], gen: NDArray[np.float64], factor: int
) -> NDArray[np.intp]:
    """The pairing of :func:`monotone_pairing`, vectorized by blocks of rows.

    The rows ``start .. stop`` search within the columns from the match before
    them to the window end of the last row, so one distance block serves
    :data:`_BLOCK` rows. With the columns beyond row ``i``'s window end set to
    inf, the first minimum of the row over ``[low, high_i)`` is the first
    *record* at or after ``low``: a column no larger than every column right
    of it (a column that is not a record has a smaller one after it, and the
    records' values do not decrease from left to right). The next record of
    every (row, column) comes from two reversed running minima, which leaves
    only the chain :math:`p_i = \\mathrm{next}_i(p_{i-1})` to walk.
    """
    n, n_gen = len(demo), len(gen)
    rows = np.arange(n)
    high = np.minimum(factor * (rows + 1), n_gen - (n - rows - 1))
    pairs = np.zeros(n, dtype=np.intp)
    low = 0
    for start in range(1, n, _BLOCK):
        stop = min(start + _BLOCK, n)
        first, last = low, int(high[stop - 1])
        block = _distances(demo[start:stop], gen[first:last])
        # only the last columns lie beyond some row's window end (high grows by <= factor)
        tail = int(high[start]) - first
        cols = np.arange(first + tail, last)
        block[:, tail:][cols[None, :] >= high[start:stop, None]] = np.inf
        right_min = np.minimum.accumulate(block[:, ::-1], axis=1)[:, ::-1]
        record = np.ones(block.shape, dtype=bool)
        np.less_equal(block[:, :-1], right_min[:, 1:], out=record[:, :-1])
        marks = np.where(record, np.arange(first, last), last)
        following = np.minimum.accumulate(marks[:, ::-1], axis=1)[:, ::-1]
        for row in range(start, stop):
            low = int(following[row - start, low - first])
            pairs[row] = low
    return pairs


def time_tolerant_error(
    target: ArrayLike, candidate: ArrayLike, scale: ArrayLike | None = None
) -> float:
    """Mean distance from each target sample to its :func:`monotone_pairing` partner.

    .. math:: e = \\frac1n \\sum_{i=0}^{n-1} \\|y_i - \\hat y_{p_i}\\|,

    :math:`p` the pairing of the coordinates divided by ``scale`` (the
    distance itself is in the original coordinates), as RiemannianFlow scores
    a reproduction.

    Parameters
    ----------
    target : array_like, shape (n, d)
    candidate : array_like, shape (n_gen, d), n_gen >= n - 1
    scale : array_like, shape (d,), optional
        Positive per-coordinate scales for the pairing; ones by default.
    """
    y = as_trajectory(target, "target")
    c = as_trajectory(candidate, "candidate")
    if c.shape[1] != y.shape[1]:
        raise ValueError(
            f"target and candidate must have the same dimension; found {y.shape[1]} and "
            f"{c.shape[1]}"
        )
    s = np.ones(y.shape[1]) if scale is None else real_array(scale, "scale")
    if s.shape != (y.shape[1],) or np.any(s <= 0):
        raise ValueError(
            f"scale must hold {y.shape[1]} positive finite numbers; found {np.shape(scale)} "
            f"{np.asarray(scale).ravel()[:4]}"
        )
    pairs = monotone_pairing(c / s, y / s)
    return float(np.linalg.norm(y - c[pairs], axis=1).mean())


def dtw_path(a: ArrayLike, b: ArrayLike) -> NDArray[np.intp]:
    """The dynamic-time-warping path of two trajectories, shape (L, 2).

    The cumulative cost :math:`D_{ij} = \\|a_i - b_j\\| + \\min(D_{i-1,j-1},
    D_{i-1,j}, D_{i,j-1})` is filled one anti-diagonal at a time (each
    depends only on the two before it) and the path is traced back from
    :math:`(P-1, Q-1)` to :math:`(0, 0)`, preferring the diagonal step on ties.

    Parameters
    ----------
    a : array_like, shape (P, d)
    b : array_like, shape (Q, d)

    Returns
    -------
    ndarray of int, shape (L, 2)
        Index pairs ``(i, j)``, from ``(0, 0)`` to ``(P - 1, Q - 1)``, each
        step advancing ``i``, ``j`` or both by one.
    """
    x = as_trajectory(a, "a")
    y = as_trajectory(b, "b")
    if x.shape[1] != y.shape[1]:
        raise ValueError(
            f"a and b must have the same dimension; found {x.shape[1]} and {y.shape[1]}"
        )
    return _dtw_paths(_distances(x, y)[None])[0]


def _dtw_paths(cost: NDArray[np.float64]) -> list[NDArray[np.intp]]:
    """:func:`dtw_path` of a batch of cost matrices (C, P, Q), one sweep for all.

    The tables are filled skewed, anti-diagonal ``s = i + j`` as row ``s``
    (``S[s, i] = D[i - 1, s - i - 1]``, border inf, the batch last), so that
    each anti-diagonal costs three contiguous slices and two minima for the
    whole batch; unskewed, the step of every cell (the first minimum of
    diagonal, up, left) is found for all cells at once and each back-trace
    only follows it.
    """
    n, p, q = cost.shape
    width = p + q - 1
    # row i of each cost matrix shifted right by i: written with a row stride of width + 1
    shifted = np.zeros((p, width + 1, n))
    shifted[:, :q] = cost.transpose(1, 2, 0)
    skewed_cost = shifted.reshape(-1, n)[: p * width].reshape(p, width, n).transpose(1, 0, 2)
    table = np.full((p + q + 1, p + 1, n), np.inf)
    table[0, 0] = 0.0
    best = np.empty((p, n))
    for s in range(2, p + q + 1):
        lo, hi = max(1, s - q), min(p, s - 1)
        out = best[: hi - lo + 1]
        np.minimum(table[s - 2, lo - 1:hi], table[s - 1, lo - 1:hi], out=out)
        np.minimum(out, table[s - 1, lo:hi + 1], out=out)
        np.add(skewed_cost[s - 2, lo - 1:hi], out, out=table[s, lo:hi + 1])
    i = np.arange(p + 1)[:, None]
    total = table[i + np.arange(q + 1)[None, :], i]
    diag, up, left = total[:-1, :-1], total[:-1, 1:], total[1:, :-1]
    steps = np.where((diag <= up) & (diag <= left), 0, np.where(up <= left, 1, 2))
    return [_trace_back(steps[..., k]) for k in range(n)]


def _trace_back(steps: NDArray[np.intp]) -> NDArray[np.intp]:
    p, q = steps.shape
    i, j = p, q
    path = [(p - 1, q - 1)]
    while (i, j) != (1, 1):
        step = steps[i - 1, j - 1]
        i, j = (i - 1, j - 1) if step == 0 else (i - 1, j) if step == 1 else (i, j - 1)
        path.append((i - 1, j - 1))
    return np.array(path[::-1], dtype=np.intp)


def retime(
    reference: ArrayLike, curve: ArrayLike, phase: ArrayLike, *, n_align: int = 200
) -> NDArray[np.float64]:
    """``curve`` re-timed to follow ``reference``: the same path, the reference's pace.

    Both are sampled on ``phase`` (increasing from 0 to 1) and resampled to
    ``n_align`` phases for :func:`dtw_path`. Reference sample :math:`i` is
    given the mean phase :math:`w_i` of the curve samples the path pairs with
    it, made non-decreasing with :math:`w = 0` and :math:`1` at the ends, and
    the result is :math:`c(w(u))`, interpolated on ``phase``.

    Parameters
    ----------
    reference, curve : array_like, shape (P, d)
    phase : array_like, shape (P,)
    n_align : int, default 200
        Samples of the warping; its cost grows as ``n_align ** 2``.
    """
    ref = as_trajectory(reference, "reference")
    cur = as_trajectory(curve, "curve")
    if ref.shape != cur.shape:
        raise ValueError(
            f"reference, curve and phase must have shapes (P, d), (P, d) and (P,); found "
            f"{ref.shape}, {cur.shape} and {np.shape(phase)}"
        )
    return retime_many(ref, cur[None], phase, n_align=n_align)[0]


def retime_many(
    reference: ArrayLike, curves: ArrayLike, phase: ArrayLike, *, n_align: int = 200
) -> NDArray[np.float64]:
    """:func:`retime` of each of ``curves`` (shape (C, P, d)) to ``reference``, one sweep.

    The same result as ``C`` calls of :func:`retime`; the dynamic time
    warpings of the batch run together (:func:`dtw_path`).
    """
    ref = as_trajectory(reference, "reference")
    cur = real_array(curves, "curves")
    u = real_array(phase, "phase")
    n_align = positive_int(n_align, "n_align", minimum=2)
    if cur.ndim != 3 or cur.shape[1:] != ref.shape or u.shape != (len(ref),):
        raise ValueError(
            f"reference, curves and phase must have shapes (P, d), (C, P, d) and (P,); found "
            f"{ref.shape}, {cur.shape} and {u.shape}"
        )
    grid = np.linspace(u[0], u[-1], n_align)
    a = _resample(ref, u, grid)
    costs = np.stack([_distances(a, _resample(c, u, grid)) for c in cur])
    out = np.empty_like(cur)
    for k, path in enumerate(_dtw_paths(costs)):
        matched = np.zeros(n_align)
        np.add.at(matched, path[:, 0], grid[path[:, 1]])
        warp = np.maximum.accumulate(matched / np.bincount(path[:, 0], minlength=n_align))
        warp[0], warp[-1] = u[0], u[-1]
        out[k] = _resample(cur[k], u, np.interp(u, grid, warp))
    return out


def _resample(y: NDArray[np.float64], src: NDArray, dst: NDArray) -> NDArray[np.float64]:
    return np.stack([np.interp(dst, src, y[:, i]) for i in range(y.shape[1])], axis=1)
