import numpy as np
import pandas as pd
import pytest
from hypothesis import given
from hypothesis import strategies as st
from scipy.linalg import logm

from evaluation.metrics import (
    MANIFOLD_COLUMNS,
    METRIC_COLUMNS,
    error_table,
    manifold_summary,
    summary_columns,
)


def _rotating(T=20):
    angles = np.linspace(0, np.pi / 2, T)
    c, s = np.cos(angles), np.sin(angles)
    R = np.stack([np.stack([c, -s], -1), np.stack([s, c], -1)], -2)
    return np.swapaxes(R, -1, -2) @ np.diag([4.0, 1.0]) @ R


def _reference_le(a, b):
    return np.linalg.norm(logm(a).real - logm(b).real)


def _reference_jbld(a, b):
    return np.log(np.linalg.det((a + b) / 2)) - 0.5 * np.log(np.linalg.det(a) * np.linalg.det(b))


def test_columns_say_the_metric():
    ref = _rotating()
    est = 1.1 * ref
    table = error_table(ref, est, t=np.arange(20) * 0.1)
    assert list(table.per_time.columns) == [
        "step", "time", "log_euclidean_distance", "jbld_divergence", "min_eigenvalue"
    ]
    assert summary_columns() == [
        "log_euclidean_distance_mean", "log_euclidean_distance_max",
        "log_euclidean_distance_final", "jbld_divergence_mean", "jbld_divergence_max",
        "jbld_divergence_final",
    ]
    assert list(table.summary.columns) == summary_columns() + list(MANIFOLD_COLUMNS)
    assert len(table.summary) == 1


def test_values_against_scipy():
    ref = _rotating()
    rng = np.random.default_rng(0)
    noise = rng.normal(scale=0.1, size=ref.shape)
    est = ref + 0.5 * (noise + np.swapaxes(noise, -1, -2))
    table = error_table(ref, est, metrics=("log_euclidean", "jbld", "affine_invariant"))
    le = [_reference_le(a, b) for a, b in zip(ref, est)]
    jb = [_reference_jbld(a, b) for a, b in zip(ref, est)]
    np.testing.assert_allclose(table.per_time["log_euclidean_distance"], le, rtol=1e-9)
    np.testing.assert_allclose(table.per_time["jbld_divergence"], jb, rtol=1e-7, atol=1e-14)
    s = table.summary.iloc[0]
    assert s["log_euclidean_distance_mean"] == pytest.approx(np.mean(le))
    assert s["log_euclidean_distance_max"] == pytest.approx(np.max(le))
    assert s["log_euclidean_distance_final"] == pytest.approx(le[-1])
    assert "affine_invariant_distance_mean" in table.summary


def test_jbld_is_the_divergence_not_its_square_root():
    a, b = np.diag([1.0, 1.0]), np.diag([4.0, 1.0])
    table = error_table(a, b[None])
    # log((1+4)/2) - 0.5 log 4 = log(2.5) - log(2)
    assert table.per_time["jbld_divergence"].iloc[0] == pytest.approx(np.log(1.25))
    assert table.per_time["log_euclidean_distance"].iloc[0] == pytest.approx(np.log(4.0))


def test_single_matrix_reference_broadcasts():
    est = _rotating(5)
    table = error_table(est[-1], est)
    assert table.per_time.shape[0] == 5
    assert table.summary["log_euclidean_distance_final"].iloc[0] == pytest.approx(0.0, abs=1e-12)
    assert table.per_time["log_euclidean_distance"].iloc[0] > 1.0


def test_zero_error_on_identical_profiles():
    ref = _rotating()
    table = error_table(ref, ref.copy())
    assert np.all(table.summary[summary_columns()].to_numpy() <= 1e-12)
    assert table.summary["non_spd_fraction"].iloc[0] == 0.0
    # the rotating profile keeps its determinant: no swelling
    assert table.summary["swelling"].iloc[0] == pytest.approx(0.0, abs=1e-12)
    assert table.summary["min_eigenvalue"].iloc[0] == pytest.approx(1.0)


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"metrics": ("euclid",)}, "metrics"),
        ({"metrics": ()}, "metrics"),
        ({"metrics": ("jbld", "jbld")}, "metrics"),
        ({"t": np.arange(3)}, "t must have shape"),
    ],
)
def test_bad_arguments(kwargs, match):
    ref = _rotating(5)
    with pytest.raises(ValueError, match=match):
        error_table(ref, ref, **kwargs)


def test_bad_shapes_and_non_spd():
    ref = _rotating(5)
    with pytest.raises(ValueError, match="reference must have shape"):
        error_table(ref[:4], ref)
    with pytest.raises(ValueError, match="estimate must have shape"):
        error_table(ref[0], ref[0])
    bad = ref.copy()
    bad[2] = -bad[2]
    with pytest.raises(ValueError, match="reference must be symmetric positive definite"):
        error_table(bad, ref)


def test_metric_names_are_exact():
    assert METRIC_COLUMNS["jbld"] == "jbld_divergence"
    assert isinstance(error_table(_rotating(3), _rotating(3)).per_time, pd.DataFrame)


# ------------------------------------------------------------------ outside the cone


def _indefinite_path(T=11):
    """Entry-wise interpolation between diag(4, 1) and diag(1, 4) with a large
    off-diagonal bump: indefinite in the middle (det = 4 - 9 sin^2 < 0)."""
    u = np.linspace(0.0, 1.0, T)
    a, d = 4.0 - 3.0 * u, 1.0 + 3.0 * u
    b = 3.0 * np.sin(np.pi * u)
    return np.stack([np.stack([a, b], -1), np.stack([b, d], -1)], -2)


def test_non_spd_samples_have_nan_distances_and_are_counted():
    est = _indefinite_path()
    ref = _rotating(11)
    table = error_table(ref, est, metrics=("log_euclidean", "jbld", "affine_invariant"))
    eig = np.linalg.eigvalsh(est)[:, 0]
    spd = eig > 0
    assert 0 < spd.sum() < len(spd)
    for column in METRIC_COLUMNS.values():
        values = table.per_time[column].to_numpy()
        assert np.all(np.isnan(values[~spd])) and np.all(np.isfinite(values[spd]))
    np.testing.assert_allclose(table.per_time["min_eigenvalue"], eig, rtol=1e-12)
    s = table.summary.iloc[0]
    assert s["non_spd_fraction"] == pytest.approx(1 - spd.mean())
    assert s["min_eigenvalue"] == pytest.approx(eig.min())
    le = [_reference_le(a, b) for a, b in zip(ref[spd], est[spd])]
    assert s["log_euclidean_distance_mean"] == pytest.approx(np.mean(le))
    assert s["log_euclidean_distance_max"] == pytest.approx(np.max(le))
    assert s["log_euclidean_distance_final"] == pytest.approx(le[-1])


def test_a_profile_with_no_spd_sample_gives_nan_not_an_error():
    est = -np.stack([np.eye(2)] * 4)
    table = error_table(np.eye(2), est)
    s = table.summary.iloc[0]
    assert s["non_spd_fraction"] == 1.0
    assert s["min_eigenvalue"] == -1.0
    assert np.isnan(s["swelling"]) and np.isnan(s["log_euclidean_distance_mean"])


def test_non_finite_samples_are_not_spd():
    est = np.stack([np.eye(2), np.full((2, 2), np.nan), np.eye(2)])
    table = error_table(np.eye(2), est)
    assert table.summary["non_spd_fraction"].iloc[0] == pytest.approx(1 / 3)
    assert np.isnan(table.summary["min_eigenvalue"].iloc[0])
    assert np.isnan(table.per_time["log_euclidean_distance"].iloc[1])


def test_swelling_of_the_euclidean_interpolation():
    # the entry-wise mean of diag(4, 1) and diag(1, 4) has determinant 6.25 > 4
    a, b = np.diag([4.0, 1.0]), np.diag([1.0, 4.0])
    u = np.linspace(0.0, 1.0, 21)[:, None, None]
    linear = (1 - u) * a + u * b
    out = manifold_summary(linear, a, b)
    assert out["swelling"] == pytest.approx(np.log(6.25) - np.log(4.0))
    assert out["non_spd_fraction"] == 0.0
    assert out["min_eigenvalue"] == pytest.approx(1.0)
    # the Log-Euclidean interpolation keeps the determinant: no swelling
    geodesic = np.stack([np.diag([4.0 ** (1 - v), 4.0**v]) for v in u.ravel()])
    assert manifold_summary(geodesic, a, b)["swelling"] == pytest.approx(0.0, abs=1e-12)


def test_swelling_end_points_can_be_given():
    est = _rotating(5)
    table = error_table(est[-1], est, start=np.eye(2), goal=2 * np.eye(2))
    # log det of the profile is log 4; the larger end is log det(2 I) = log 4
    assert table.summary["swelling"].iloc[0] == pytest.approx(0.0, abs=1e-12)


@given(st.integers(0, 2**31 - 1), st.integers(1, 12), st.sampled_from([2, 3]))
def test_any_symmetric_profile_gives_a_table(seed, T, m):
    """Symmetric estimates with eigenvalues of either sign never raise; the
    counts and the minimum match numpy's eigenvalues."""
    rng = np.random.default_rng(seed)
    a = rng.normal(size=(T, m, m))
    est = a + np.swapaxes(a, -1, -2) + rng.uniform(-1.0, 3.0) * np.eye(m)
    table = error_table(np.eye(m), est, metrics=("log_euclidean", "affine_invariant"))
    eig = np.linalg.eigvalsh(est)[:, 0]
    s = table.summary.iloc[0]
    assert s["non_spd_fraction"] == pytest.approx(np.mean(eig <= 0))
    assert s["min_eigenvalue"] == pytest.approx(eig.min())
    distances = table.per_time["log_euclidean_distance"].to_numpy()
    np.testing.assert_array_equal(np.isnan(distances), eig <= 0)
