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
    return _dtw_paths(x, y[None])[0]


def _cost_table(a: NDArray[np.float64], b: NDArray[np.float64]) -> NDArray[np.float64]:
    """The DTW table of ``a`` (P, d) against a batch ``b`` (C, Q, d), before the sweep.

    Shape (P + Q + 1, P + 1, C), skewed: entry ``[s, i, k]`` is the cell
    ``(i - 1, s - i - 1)`` of curve ``k``, so that each anti-diagonal of the whole
    batch is one contiguous block. It holds the costs ``|a_i - b_kj|`` (summed as
    :func:`_distances`, bit for bit, one curve at a time in two (Q, P) buffers),
    inf on the borders ``i = 0`` and ``j = 0`` and 0 at their corner; the
    entries beyond the last row or column are left unset (the sweep and the
    back-trace read none of them).
    """
    p, (n, q, d) = len(a), b.shape
    table = np.empty((p + q + 1, p + 1, n))
    size = table.itemsize
    # element (j, i, k) of this view is table[i + j + 2, i + 1, k], the cost of (i, j)
    costs = np.lib.stride_tricks.as_strided(
        table[2, 1:], shape=(q, p, n), strides=((p + 1) * n * size, (p + 2) * n * size, size))
    columns = np.ascontiguousarray(a.T)
    total, term = np.empty((q, p)), np.empty((q, p))
    for k in range(n):
        np.subtract(b[k, :, 0, None], columns[0], out=total)
        np.square(total, out=total)
        for c in range(1, d):
            np.subtract(b[k, :, c, None], columns[c], out=term)
            np.square(term, out=term)
            total += term
        np.sqrt(total, out=costs[:, :, k])
    table[:, 0] = np.inf
    table[np.arange(1, p + 1), np.arange(1, p + 1)] = np.inf
    table[0, 0] = 0.0
    return table


def _dtw_paths(a: NDArray[np.float64], b: NDArray[np.float64]) -> list[NDArray[np.intp]]:
    """:func:`dtw_path` of ``a`` (P, d) with each of a batch ``b`` (C, Q, d), one sweep for all.

    The sweep adds to each anti-diagonal of :func:`_cost_table` the minimum of
    its three predecessors, ``S[s, i] += min(S[s-2, i-1], S[s-1, i-1], S[s-1, i])``:
    two minima and a sum over contiguous blocks of the whole batch; each
    back-trace then compares the three predecessors of its own cells only.
    """
    p, (n, q, _) = len(a), b.shape
    table = _cost_table(a, b)
    rows = table.reshape(p + q + 1, (p + 1) * n)
    best = np.empty(p * n)
    minimum, add = np.minimum, np.add
    for s in range(2, p + q + 1):
        # the cells 1 + max(0, s - q - 1) .. min(p, s - 1), n entries each
        lo, hi = (1 if s <= q + 1 else s - q) * n, (p if s > p else s - 1) * n
        low = best[: hi - lo + n]
        before, out = rows[s - 1], rows[s, lo:hi + n]
        minimum(rows[s - 2, lo - n:hi], before[lo - n:hi], out=low)
        minimum(low, before[lo:hi + n], out=low)
        add(out, low, out=out)
    return [_trace_back(table, k) for k in range(n)]


#: The index steps back to the diagonal, upper and left predecessor of a cell.
_BACK = np.array([[1, 1], [1, 0], [0, 1]], dtype=np.intp)


def _trace_back(table: NDArray[np.float64], k: int) -> NDArray[np.intp]:
    """The path of curve ``k`` through the swept ``table`` of :func:`_dtw_paths`.

    From the last cell back to the first, the step to the first minimum of the
    diagonal, upper and left predecessors, compared as Python floats at their
    flat offsets in the table.
    """
    rows, width, n = table.shape
    p = width - 1
    q = rows - 1 - p
    cells = memoryview(table.reshape(-1))
    to_diag, to_up, to_left = (2 * p + 3) * n, (p + 2) * n, (p + 1) * n
    pos, first = ((p + q) * (p + 1) + p) * n + k, (2 * p + 3) * n + k
    moves: list[int] = []
    append = moves.append
    while pos != first:
        diag, up, left = cells[pos - to_diag], cells[pos - to_up], cells[pos - to_left]
        if diag <= up and diag <= left:
            pos -= to_diag
            append(0)
        elif up <= left:
            pos -= to_up
            append(1)
        else:
            pos -= to_left
            append(2)
    path = np.empty((len(moves) + 1, 2), dtype=np.intp)
    path[0] = 0
    np.cumsum(_BACK[moves], axis=0, out=path[1:])
    return np.ascontiguousarray((np.array([p - 1, q - 1]) - path)[::-1])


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
    out = np.empty_like(cur)
    paths = _dtw_paths(a, np.stack([_resample(c, u, grid) for c in cur]))
    for k, path in enumerate(paths):
        matched = np.zeros(n_align)
        np.add.at(matched, path[:, 0], grid[path[:, 1]])
        warp = np.maximum.accumulate(matched / np.bincount(path[:, 0], minlength=n_align))
        warp[0], warp[-1] = u[0], u[-1]
        out[k] = _resample(cur[k], u, np.interp(u, grid, warp))
    return out


def _resample(y: NDArray[np.float64], src: NDArray, dst: NDArray) -> NDArray[np.float64]:
    return np.stack([np.interp(dst, src, y[:, i]) for i in range(y.shape[1])], axis=1)
