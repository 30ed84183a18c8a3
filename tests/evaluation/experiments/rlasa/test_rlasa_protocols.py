"""Tests of evaluation.rlasa_protocols on hand-computable cases."""

import math
from importlib import resources

import numpy as np
import pytest
from helpers import WITHOUT_LASA, prints
from hypothesis import given
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from evaluation import rlasa_protocols as rp
from evaluation.datasets.rlasa import SHAPES, from_tangent, tangent


def _published_loop(X, Y):
    """The published pairing, restated with Python lists (RiemannianFlow's find_pair)."""
    N = len(X) // len(Y) + 1 if len(X) > len(Y) else len(Y) // len(X) + 1
    inds = [0]
    for i in range(1, len(Y)):
        window = list(range(inds[-1], min(N * (i + 1), len(X) - (len(Y) - i - 1))))
        d = [float(np.linalg.norm(Y[i] - X[n])) for n in window]
        inds.append(inds[-1] + d.index(min(d)))
    return inds


@pytest.mark.parametrize(
    "generated, demo, expected",
    [
        ([[0], [0.9], [2.2]], [[0], [1], [2]], [0, 1, 2]),
        # sample 1 stays on generated 0 (4 > 1); sample 2 may jump to 2
        ([[0], [5], [1.1]], [[0], [1], [2]], [0, 0, 2]),
        # n_gen = 2 n: N = 3, the windows reach ahead
        ([[0], [9], [9], [9], [1], [2]], [[0], [1], [2]], [0, 4, 5]),
        # the exact match at generated 2 is outside sample 1's window [0, 2)
        ([[0], [5], [1], [3]], [[0], [1], [2], [3]], [0, 0, 2, 3]),
    ],
)
def test_monotone_pairing_by_hand(generated, demo, expected):
    np.testing.assert_array_equal(rp.monotone_pairing(generated, demo), expected)


@given(
    arrays(np.float64, st.tuples(st.integers(9, 30), st.just(2)),
           elements=st.floats(-5, 5, allow_nan=False)),
    st.integers(8, 12),
)
def test_monotone_pairing_matches_the_published_loop(generated, n):
    demo = generated[::-1][:n] + 0.25
    pairs = rp.monotone_pairing(generated, demo)
    assert pairs.tolist() == _published_loop(generated, demo)
    assert pairs[0] == 0 and np.all(np.diff(pairs) >= 0) and pairs[-1] < len(generated)


def test_identical_trajectories_score_zero():
    t = np.linspace(0.0, 1.0, 50)[:, None]
    v = np.hstack([40 * (1 - t), -20 * (1 - t) ** 2, 10 * np.sin(3 * t) * (1 - t)])
    X = from_tangent(v)
    center, scale = rp.pairing_scale(v)
    np.testing.assert_array_equal(rp.monotone_pairing((v - center) / scale, (v - center) / scale),
                                  np.arange(50))
    score = rp.riemannianflow_score(X, X, v, v, center, scale)
    assert score == {"mean_log_euclidean": 0.0, "max_log_euclidean": 0.0, "n_generated": 50}
    sds = rp.sdsrm_score(v, v, step=10)
    assert sds["rmse"] == 0.0 and sds["converged_10"] and sds["converged_5"]


def test_riemannianflow_score_of_a_scaled_reproduction():
    # X -> e^c X shifts logm by c I (tangent by 100 c (1, 1, 0), perpendicular to this
    # path, so the pairing is the identity): every paired distance is c sqrt(2)
    s = np.linspace(30, 0, 40)
    v = np.column_stack([s, -s, np.zeros(40)])
    X = from_tangent(v)
    c = 0.02
    Y = math.exp(c) * X
    score = rp.riemannianflow_score(X, Y, v, tangent(Y), np.zeros(3), np.ones(3))
    assert score["mean_log_euclidean"] == pytest.approx(c * math.sqrt(2), rel=1e-9)
    assert score["max_log_euclidean"] == pytest.approx(c * math.sqrt(2), rel=1e-9)


def test_pairing_refuses_what_the_published_loop_cannot_pair():
    with pytest.raises(ValueError, match="at least n - 1 = 9 samples"):
        rp.monotone_pairing(np.zeros((8, 3)), np.zeros((10, 3)))
    with pytest.raises(ValueError, match="same dimension"):
        rp.monotone_pairing(np.zeros((10, 2)), np.zeros((10, 3)))
    with pytest.raises(ValueError, match="constant"):
        rp.pairing_scale(np.ones((5, 3)))


def test_sdsrm_indices():
    idx = rp.sdsrm_indices(1000)
    assert idx.size == 101 and idx[0] == 0 and idx[-2:].tolist() == [990, 999]
    assert rp.sdsrm_indices(21).tolist() == [0, 10, 20, 20]  # MATLAB's [1:10:21 21]
    with pytest.raises(ValueError, match="n must be an integer >= 2"):
        rp.sdsrm_indices(1)
    with pytest.raises(ValueError, match=r"step must be an integer >= 1; found None"):
        rp.sdsrm_indices(21, None)


def test_sdsrm_score_by_hand():
    demo = np.column_stack([np.linspace(10, 0, 11), np.zeros(11), np.zeros(11)])
    off = rp.sdsrm_score(demo, demo + [3.0, 4.0, 0.0])  # errors 5 at 0, 10, 10
    assert off["rmse"] == pytest.approx(5.0) and off["final_error"] == pytest.approx(5.0)
    assert off["initial_distance"] == pytest.approx(10.0)
    assert not off["converged_10"] and not off["converged_5"]
    near = demo.copy()
    near[-1] = [0.7, 0.0, 0.0]  # 0.7 < 10 % of 10, not < 5 %
    score = rp.sdsrm_score(demo, near)
    assert score["converged_10"] and not score["converged_5"]
    assert score["rmse"] == pytest.approx(math.sqrt((0 + 0.49 + 0.49) / 3))
    with pytest.raises(ValueError, match="demonstration's grid"):
        rp.sdsrm_score(demo, demo[:-1])


def test_sdsrm_statistics_use_matlab_std():
    assert rp.sdsrm_statistics([1.0, 2.0, 3.0]) == {"mean": 2.0, "min": 1.0, "max": 3.0,
                                                    "std": 1.0}


def test_held_out_splits_are_all_rotations():
    assert rp.held_out_splits(4) == [([1, 2, 3], 0), ([0, 2, 3], 1), ([0, 1, 3], 2),
                                     ([0, 1, 2], 3)]
    with pytest.raises(ValueError, match="n_demos"):
        rp.held_out_splits(1)


def test_published_errors_ship_with_their_source():
    table = rp.published_riemannianflow()
    assert table["shape"].tolist() == list(SHAPES)
    assert table["avg_log_euclidean"].mean() == pytest.approx(0.0205, abs=5e-5)
    assert table.set_index("shape").loc["heee", "max_log_euclidean"] == 0.2723
    text = resources.files("evaluation").joinpath("data", "riemannianflow_rlasa_spd.csv")
    header = text.read_text(encoding="utf-8").splitlines()[:2]
    assert "IEEE Access" in header[0] and "WeitaoZC/iflow" in header[1]
    assert rp.SDSRM_SHAPES == SHAPES[:26]


def test_wins_is_strict():
    assert rp.wins([1.0, 2.0, 3.0], [2.0, 2.0, 2.0]) == 1
    with pytest.raises(ValueError, match="same shape"):
        rp.wins([1.0], [1.0, 2.0])


def test_modules_import_without_the_lasa_extra():
    code = (
        "from evaluation.experiments.rlasa import dataset, figures, runner\n"
        "try:\n"
        "    dataset.load('Angle')\n"
        "except ImportError as exc:\n"
        "    print('lasa' in str(exc))\n"
    )
    assert prints(WITHOUT_LASA + code) == "True"
