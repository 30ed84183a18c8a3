"""Tests of spd_envs.Demonstration."""

import numpy as np
import pytest

from spd_envs import Demonstration
from spd_envs.demonstration import check_times
from spd_envs.manifold import random_spd


def make(T=5, m=2, **kwargs):
    return Demonstration(t=0.1 * np.arange(T), X=random_spd(m, T, rng=0), **kwargs)


def test_fields_are_validated_read_only_arrays():
    demo = make(positions=np.zeros((5, 2)), forces=np.ones(5))
    assert demo.n_samples == 5 and demo.dim == 2
    assert demo.duration == pytest.approx(0.4)
    assert demo.forces.shape == (5, 1)
    with pytest.raises(ValueError):
        demo.X[0, 0, 0] = 1.0


def test_to_frame_is_tidy():
    demo = make(m=3, positions=np.arange(10.0).reshape(5, 2))
    frame = demo.to_frame()
    assert list(frame.columns) == [
        "t", "X_00", "X_01", "X_02", "X_11", "X_12", "X_22", "position_0", "position_1"
    ]
    assert len(frame) == 5
    np.testing.assert_allclose(frame["X_12"], demo.X[:, 1, 2])


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"t": [0.0, 0.2, 0.1], "X": np.stack([np.eye(2)] * 3)}, r"strictly increasing; t\[2\]"),
        ({"t": [0.0, np.nan], "X": np.stack([np.eye(2)] * 2)}, "t must be finite"),
        ({"t": [0.0, 1.0], "X": np.stack([np.eye(2)] * 3)}, "one matrix per time"),
        ({"t": [0.0, 1.0], "X": np.stack([np.eye(2), -np.eye(2)])}, "at index 1"),
        ({"t": [0.0, 1.0], "X": np.eye(2)}, r"shape \(T, m, m\)"),
        (
            {"t": [0.0, 1.0], "X": np.stack([np.eye(2)] * 2), "positions": np.zeros((3, 2))},
            "positions must have shape",
        ),
    ],
)
def test_bad_input_is_rejected(kwargs, match):
    with pytest.raises(ValueError, match=match):
        Demonstration(**kwargs)


@pytest.mark.parametrize(
    "t, match",
    [([], r"shape \(T,\)"), ([[0.0, 1.0]], r"shape \(T,\)"), ([0.0, np.inf], "finite"),
     ([0.0, 1.0, 1.0], r"grid\[2\] = 1 <= grid\[1\]"), ("abc", "1-d array of times")],
)
def test_check_times_names_the_argument(t, match):
    with pytest.raises(ValueError, match=match):
        check_times(t, "grid")
    np.testing.assert_array_equal(check_times([0, 1, 3]), [0.0, 1.0, 3.0])


def test_complex_samples_and_times_are_refused():
    t = np.linspace(0.0, 1.0, 3)
    x = random_spd(2, 3, rng=0)
    with pytest.raises(ValueError, match="X must be an array of real numbers"):
        Demonstration(t, x + 0j)
    with pytest.raises(ValueError, match="t must be an array of real numbers"):
        Demonstration(t + 0j, x)
    with pytest.raises(ValueError, match="positions must be an array of real numbers"):
        Demonstration(t, x, positions=np.zeros((3, 2)) + 1j)
