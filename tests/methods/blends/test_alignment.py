"""Tests of methods.blends.alignment: DTW against a naive reference, re-timing, the error."""

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from methods.blends.alignment import dtw_path, retime, time_tolerant_error

U = np.linspace(0.0, 1.0, 300)


def _path(u):
    return np.stack([np.cos(2 * u) * (1 - u), np.sin(3 * u) * (1 - u), 0.5 * (1 - u) ** 2], 1)


def _naive_dtw_cost(a, b):
    """Optimal DTW cost by the textbook double loop (no anti-diagonals, no numpy broadcasting)."""
    p, q = len(a), len(b)
    total = [[np.inf] * q for _ in range(p)]
    for i in range(p):
        for j in range(q):
            c = float(np.sqrt(np.sum((a[i] - b[j]) ** 2)))
            if i == 0 and j == 0:
                total[i][j] = c
                continue
            before = []
            if i > 0:
                before.append(total[i - 1][j])
            if j > 0:
                before.append(total[i][j - 1])
            if i > 0 and j > 0:
                before.append(total[i - 1][j - 1])
            total[i][j] = c + min(before)
    return total[p - 1][q - 1]


@given(st.integers(1, 9), st.integers(1, 9), st.integers(1, 3), st.integers(0, 2**31 - 1),
       st.booleans())
def test_dtw_path_is_valid_and_optimal(p, q, d, seed, integer):
    rng = np.random.default_rng(seed)
    # small integers make many ties, where the trace-back must still follow an optimal path
    a = rng.integers(-2, 3, (p, d)).astype(float) if integer else rng.normal(size=(p, d))
    b = rng.integers(-2, 3, (q, d)).astype(float) if integer else rng.normal(size=(q, d))
    path = dtw_path(a, b)
    assert path.shape[1] == 2 and path.dtype.kind == "i"
    assert tuple(path[0]) == (0, 0) and tuple(path[-1]) == (p - 1, q - 1)
    steps = {tuple(s) for s in np.diff(path, axis=0)}
    assert steps <= {(1, 0), (0, 1), (1, 1)}
    cost = np.linalg.norm(a[path[:, 0]] - b[path[:, 1]], axis=1).sum()
    assert cost == pytest.approx(_naive_dtw_cost(a, b), rel=1e-12, abs=1e-12)


def test_dtw_path_of_a_curve_with_itself_is_the_diagonal():
    path = dtw_path(_path(U[::10]), _path(U[::10]))
    np.testing.assert_array_equal(path, np.repeat(np.arange(30), 2).reshape(30, 2))


def test_dtw_path_refuses_mismatched_dimensions():
    with pytest.raises(ValueError, match="same dimension"):
        dtw_path(np.zeros((3, 2)), np.zeros((4, 3)))


def test_retime_undoes_a_smooth_monotone_warp():
    reference = _path(U)
    # the same path at another pace: phi(0) = 0, phi(1) = 1, phi' = 1 + 0.6 cos(pi u) > 0
    warped = _path(U + 0.6 * np.sin(np.pi * U) / np.pi)
    before = np.linalg.norm(warped - reference, axis=1).max()
    # the warp is resolved to one step of the n_align grid, so the residual is at most the
    # distance the path travels in one such step (max speed 3.32 here; measured residual
    # 0.0128 for n_align = 200 and 0.0065 for 400, against a bound of 0.0167 and 0.0083)
    dense = _path(np.linspace(0.0, 1.0, 10001))
    speed = np.linalg.norm(np.diff(dense, axis=0), axis=1).max() * 10000
    residuals = []
    for n_align in (200, 400):
        out = retime(reference, warped, U, n_align=n_align)
        residuals.append(np.linalg.norm(out - reference, axis=1).max())
        assert residuals[-1] < speed / (n_align - 1)
        np.testing.assert_array_equal(out[[0, -1]], warped[[0, -1]])
    assert residuals[0] < 0.1 * before  # before = 0.255
    assert residuals[1] < 0.6 * residuals[0]  # it converges with the grid


def test_retime_keeps_a_curve_that_already_has_the_reference_pace():
    reference = _path(U)
    np.testing.assert_allclose(retime(reference, reference, U), reference, rtol=0, atol=1e-12)


def test_retime_bad_input():
    with pytest.raises(ValueError, match="n_align"):
        retime(_path(U), _path(U), U, n_align=1)
    with pytest.raises(ValueError, match="shapes"):
        retime(_path(U), _path(U[:-1]), U)
    with pytest.raises(ValueError, match="phase"):
        retime(_path(U), _path(U), U + 1j)


def test_time_tolerant_error_is_zero_for_identical_trajectories():
    assert time_tolerant_error(_path(U), _path(U)) == 0.0
    assert time_tolerant_error(_path(U), _path(U), scale=[1.0, 2.0, 0.5]) == 0.0


def test_time_tolerant_error_by_hand():
    target = np.array([[0.0], [1.0], [2.0], [3.0]])
    candidate = np.array([[0.0], [2.0], [2.2], [3.0]])
    # window factor N = 4 // 4 + 1 = 2. Sample 1: j in [0, 2), |0-1| = |2-1| = 1, the first
    # wins (j = 0, error 1). Sample 2: j in [0, 3), nearest is 2.0 (j = 1, error 0).
    # Sample 3: j in [1, 4), nearest is 3.0 (j = 3, error 0). Mean (0 + 1 + 0 + 0) / 4.
    assert time_tolerant_error(target, candidate) == pytest.approx(0.25, abs=1e-15)
    # sample by sample it would be (0 + 1 + 0.2 + 0) / 4 = 0.3
    # the scale only changes the pairing; the distance stays in the original coordinates
    assert time_tolerant_error(target, candidate, scale=[5.0]) == pytest.approx(0.25, abs=1e-15)
    # a scale per coordinate does change the pairing: in 2-D, sample 1 = (1, 0) against
    # the candidates (0, 5), (1, 0.9), (0, 0.1) (distances 5.10, 0.9, 1.005: j = 1)
    target2 = np.array([[0.0, 0.0], [1.0, 0.0]])
    candidate2 = np.array([[0.0, 5.0], [1.0, 0.9], [0.0, 0.1]])
    assert time_tolerant_error(target2, candidate2) == pytest.approx((5 + 0.9) / 2, abs=1e-14)
    # the first coordinate divided by 10: (0.1, 0) against (0, 5), (0.1, 0.9), (0, 0.1)
    # (5.00, 0.9, 0.141: j = 2), and the error of that pair is |(1, 0) - (0, 0.1)|
    e = time_tolerant_error(target2, candidate2, scale=[10.0, 1.0])
    assert e == pytest.approx((5 + np.hypot(1.0, 0.1)) / 2, abs=1e-14)


def test_time_tolerant_error_forgives_a_faster_pace():
    n = 200
    target = _path(np.linspace(0.0, 1.0, n))
    # the same path played twice as fast, then held at its end
    faster = _path(np.minimum(2 * np.linspace(0.0, 1.0, n), 1.0))
    pointwise = np.linalg.norm(target - faster, axis=1).mean()
    tolerant = time_tolerant_error(target, faster)
    # every even target sample has an exact partner, every odd one is at most one sample
    # step (max speed 3.32 / 199 = 0.017) from one
    assert tolerant < 0.5 * 3.32 / (n - 1)
    assert pointwise > 0.3
    assert tolerant < 0.05 * pointwise


@pytest.mark.parametrize("scale, found", [([1.0, 2.0], r"\(2,\)"), ([1.0, 0.0, 1.0], "0"),
                                          ([1.0, -1.0, 1.0], "-1"), ([[1.0, 1.0, 1.0]], "1, 3")])
def test_time_tolerant_error_scale_validation(scale, found):
    with pytest.raises(ValueError, match=f"scale must hold 3 positive finite numbers.*{found}"):
        time_tolerant_error(_path(U), _path(U), scale=scale)
    with pytest.raises(ValueError, match="scale must be finite"):
        time_tolerant_error(_path(U), _path(U), scale=[1.0, np.nan, 1.0])


def test_time_tolerant_error_refuses_complex_nan_and_bad_shapes():
    with pytest.raises(ValueError, match="target must be an array of real numbers.*complex"):
        time_tolerant_error(_path(U) + 0j, _path(U))
    bad = _path(U)
    bad[3, 1] = np.nan
    with pytest.raises(ValueError, match="candidate must be finite"):
        time_tolerant_error(_path(U), bad)
    with pytest.raises(ValueError, match=r"target must have shape \(T, d\)"):
        time_tolerant_error(np.zeros(5), _path(U))
    with pytest.raises(ValueError, match="same dimension"):
        time_tolerant_error(_path(U), _path(U)[:, :2])
