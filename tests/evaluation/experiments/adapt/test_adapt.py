"""The adapt experiment: tables, seeding, references, figures, CLI registration."""

import numpy as np
import pytest

from evaluation import registry
from evaluation.adapt import AdaptSettings, DirectionalForce, adapt, force_aligned_stiffness
from evaluation.settings import Settings

pytestmark = pytest.mark.integration

TINY = AdaptSettings(iterations=3, population=3, train_episodes=1, eval_episodes=2,
                     grid_eigenvalues=3, grid_angles=2, grid_episodes=1)


@pytest.fixture(scope="module")
def result():
    return adapt(Settings.quick(), seeds=(0,), learners=["pibb"], adapt_settings=TINY,
                 quick=True)


def test_tables_and_summary(result):
    rows = result.tables["adapt"]
    assert set(rows["method"]) == {"imitated", "constant", "force-aligned", "pibb"}
    assert np.all(np.isfinite(rows["return"]))
    pibb = rows[rows["method"] == "pibb"].iloc[0]
    # (population + mean) x training episodes x horizon per iteration
    assert pibb["env_steps"] == 3 * (3 + 1) * 1 * 400
    curves = result.tables["adapt_curves"]
    assert list(curves["iteration"]) == [1, 2, 3]
    summary = result.summary["adapt_summary"].set_index("method")
    assert summary.loc["imitated", "gap_closed_mean"] == 0.0
    best = max(summary.loc["constant", "return_mean"], summary.loc["force-aligned", "return_mean"])
    gap = (summary.loc["pibb", "return_mean"] - summary.loc["imitated", "return_mean"]) / (
        best - summary.loc["imitated", "return_mean"])
    np.testing.assert_allclose(summary.loc["pibb", "gap_closed_mean"], gap)
    profiles = result.tables["adapt_profiles"]
    assert len(profiles[profiles["method"] == "pibb"]) == 400


def test_same_seed_same_result(result):
    again = adapt(Settings.quick(), seeds=(0,), learners=["pibb"], adapt_settings=TINY,
                  quick=True)
    np.testing.assert_array_equal(again.tables["adapt"]["return"], result.tables["adapt"]["return"])


def test_the_situation_defeats_imitation(result):
    rows = result.tables["adapt"].set_index("method")["return"]
    assert rows["imitated"] < 2.0 * rows["force-aligned"]  # returns are negative


def test_directional_force_and_hand_derived_stiffness():
    force = DirectionalForce((3.0, 0.5), angle=np.pi / 4)
    f = force.sample(np.random.default_rng(0), np.arange(20000) * 0.01, 2)
    u = np.array([1.0, 1.0]) / np.sqrt(2)
    ratio = np.std(f @ u) / np.std(f @ np.array([-u[1], u[0]]))
    assert 4.0 < ratio < 8.0
    k = force_aligned_stiffness(force)
    w, v = np.linalg.eigh(k)
    # k_i = cbrt(2 sigma_i^2 m k_max / s^2): 1129 -> the bound 1000 along, 342 across
    np.testing.assert_allclose(w, [np.cbrt(2 * 25 * 2 * 1000 / 0.05**2), 1000.0])
    np.testing.assert_allclose(abs(v[:, 1] @ u), 1.0)


def test_figures_are_drawn(result):
    pytest.importorskip("matplotlib")
    figures = registry.experiment("adapt").figures
    assert [stem for stem, _, _ in figures] == ["adapt_learning_curves", "adapt_ellipses"]
    for _, fn, every in figures:
        fig = fn(result.tables, 40) if every else fn(result.tables)
        assert fig.axes


def test_registered_and_bad_input():
    exp = registry.experiment("adapt")
    assert not exp.in_all
    with pytest.raises(ValueError, match="learners"):
        adapt(learners=["sac"], adapt_settings=TINY)
    with pytest.raises(ValueError, match="spd-dmp"):
        adapt(methods=["gmr-4"], adapt_settings=TINY)
    with pytest.raises(ValueError, match="iterations"):
        adapt(iterations=0, adapt_settings=TINY)
