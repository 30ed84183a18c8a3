"""Tests of the generalize experiment: draws, shape reference, tables and the paper's case."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

import methods
from evaluation import cli
from evaluation.generalize import (
    DEFAULT_METHODS,
    PAPER_GOAL,
    _schedule,
    draw_targets,
    generalize,
    make_method,
    shape_reference,
)
from evaluation.settings import Settings
from spd_envs import Demonstration
from spd_envs import manifold as mf
from spd_envs.mass_spring_damper.demos import minimum_jerk
from spd_envs.spaces import SPDSpace

pytestmark = pytest.mark.integration


@pytest.fixture(scope="module")
def result():
    return generalize(seeds=(0,), n_goals=3, n_episodes=1)


def _diagonal_demo() -> Demonstration:
    """An axis-aligned profile: every matrix commutes with every other."""
    t = 0.01 * np.arange(400)
    u = minimum_jerk(t / t[-1])[:, None]
    eig = np.exp((1 - u) * np.log([400.0, 100.0]) + u * np.log([100.0, 400.0]))
    bump = 1.0 + 0.3 * np.sin(np.pi * u)  # not a geodesic: a shape to keep
    X = np.zeros((t.size, 2, 2))
    X[:, [0, 1], [0, 1]] = eig * bump
    return Demonstration(t=t, X=X)


# ------------------------------------------------------------------ building blocks


def test_draws_are_shared_by_methods_and_differ_by_seed():
    space = SPDSpace(2, 10.0, 1000.0)
    goals, starts = draw_targets(0, 5, space)
    again, _ = draw_targets(0, 5, space)
    other, _ = draw_targets(1, 5, space)
    np.testing.assert_array_equal(goals, again)
    assert not np.allclose(goals, other) and not np.allclose(goals, starts)
    for x in np.concatenate([goals, starts]):
        assert space.contains(x)


def test_shape_reference_in_closed_form_for_commuting_matrices():
    """For diagonal matrices Exp_D(c B_{A->D}(Log_A A')) = D (A'/A)^c entry-wise."""
    demo = _diagonal_demo()
    anchor = demo.X[-1]
    targets = np.stack([np.diag([50.0, 200.0]), np.diag([700.0, 30.0])])
    c = np.linspace(0.0, 1.0, demo.n_samples)
    ref = shape_reference(demo.X, anchor, targets, c)
    ratio = np.diagonal(targets, axis1=-2, axis2=-1) / np.diag(anchor)
    expected = np.diagonal(demo.X, axis1=-2, axis2=-1)[None] * ratio[:, None] ** c[None, :, None]
    np.testing.assert_allclose(np.diagonal(ref, axis1=-2, axis2=-1), expected, rtol=1e-10)
    np.testing.assert_allclose(ref[..., 0, 1], 0.0, atol=1e-9)
    np.testing.assert_allclose(ref[:, -1], targets, rtol=1e-10)


def test_schedules_of_the_shape_reference():
    demo = _diagonal_demo()
    policy = methods.SPDDMP().fit(demo)
    t, tau, k = demo.t, policy.tau_, 200
    goal = _schedule("goal", policy, t, tau, k)
    switch = _schedule("switch", policy, t, tau, k)
    start = _schedule("start", policy, t, tau, k)
    assert goal[0] == 0.0 and goal[-1] == pytest.approx(1.0, abs=1e-6)
    np.testing.assert_allclose(start, 1.0 - goal)
    np.testing.assert_array_equal(switch[: k + 2], 0.0)
    assert switch[k + 2] > 0 and switch[-1] == pytest.approx(1.0, abs=1e-3)


def test_a_linear_dmp_in_log_coordinates_keeps_the_shape_exactly():
    """With commuting matrices the Log-Euclidean DMP and SPD-DMP are linear in
    logm: by superposition their shape error is their reproduction error,
    sample by sample; the entry-wise DMP's is far larger."""
    demo = _diagonal_demo()
    new = np.diag([50.0, 200.0])[None]
    for name in DEFAULT_METHODS:
        policy = make_method(name, Settings()).fit(demo)
        X = policy.reproduce(goal=new)[0]
        c = _schedule("goal", policy, demo.t, policy.tau_, 200)
        ref = shape_reference(demo.X, demo.X[-1], new, c)[0]
        fit = mf.log_euclidean(policy.reproduce(), demo.X)
        spd = np.asarray(mf.is_spd(X))
        shape = mf.log_euclidean(X[spd], ref[spd])
        if name in ("log-euclidean-dmp", "spd-dmp"):
            assert spd.all()
            np.testing.assert_allclose(shape, fit, rtol=0, atol=1e-8)
        else:
            assert shape.mean() > 100 * fit.mean()


def test_make_method_gives_every_dmp_spd_dmp_gains():
    settings = Settings(dmp_params={"alpha_z": 40.0, "whiten": True})
    for name in DEFAULT_METHODS:
        policy = make_method(name, settings)
        assert policy.alpha_z == 40.0
    assert make_method("spd-dmp", settings).whiten is True


# ------------------------------------------------------------------ the experiment


def test_tables_and_columns(result):
    table = result.tables["generalize"]
    assert set(table["method"]) == set(DEFAULT_METHODS)
    counts = table.groupby(["method", "condition"]).size()
    assert (counts.xs("goal", level="condition") == 4).all()  # 3 draws + the paper's case
    assert (counts.xs("start", level="condition") == 3).all()
    for column in ("non_spd_fraction", "min_eigenvalue", "swelling", "final_distance",
                   "max_step_ratio", "shape_error_mean", "episode_completed",
                   "energy_injected_total"):
        assert column in table
    ran = table["episode_completed"].notna()
    assert (table.loc[ran, "condition"] != "start").all()
    assert ran.sum() == 4 * 2 * 2  # 1 draw + the paper's case, goal and switch, 4 methods
    summary = result.summary["generalize_summary"]
    assert len(summary) == 4 * 3 and (summary["profiles"] == 3).all()
    assert list(result.summary["generalize_paper_case"]["condition"].unique()) == [
        "goal", "switch"]


def test_the_paper_case_separates_the_entry_wise_dmp(result):
    paper = result.summary["generalize_paper_case"].set_index(["method", "condition"])
    euclid = paper.loc[("euclidean-dmp", "goal")]
    assert euclid["non_spd_fraction"] > 0.5 and euclid["min_eigenvalue"] < 0
    assert 0 < euclid["first_non_spd_time"] < 1.0
    assert euclid["episode_failure"] == "not positive definite"
    assert paper.loc[("euclidean-dmp", "switch"), "non_spd_fraction"] > 0
    for name in ("spd-dmp", "cholesky-dmp", "log-euclidean-dmp"):
        for condition in ("goal", "switch"):
            row = paper.loc[(name, condition)]
            assert row["non_spd_fraction"] == 0 and row["min_eigenvalue"] > 0
            assert row["episodes_completed"] == "1/1"
            assert row["final_distance"] < 1e-3
    # the affine-invariant and Log-Euclidean DMPs never swell above both ends
    assert paper.loc[("spd-dmp", "goal"), "swelling"] <= 1e-9


def test_the_profiles_of_the_paper_case(result):
    profiles = result.tables["generalize_profiles"]
    part = profiles[(profiles["method"] == "euclidean-dmp") & (profiles["condition"] == "goal")]
    X = mf.mat(part[["stiffness_mandel_0", "stiffness_mandel_1", "stiffness_mandel_2"]])
    np.testing.assert_allclose(X[-1], PAPER_GOAL, atol=1e-2)
    np.testing.assert_allclose(part["min_eigenvalue"], np.linalg.eigvalsh(X)[:, 0], rtol=1e-9,
                               atol=1e-9)


def test_deterministic_under_its_seeds(result):
    again = generalize(seeds=(0,), n_goals=3, n_episodes=1, methods=["log-euclidean-dmp"])
    ours = result.tables["generalize"]
    ours = ours[ours["method"] == "log-euclidean-dmp"].reset_index(drop=True)
    pd.testing.assert_frame_equal(again.tables["generalize"], ours)


def test_methods_without_a_goal_are_left_out_and_named():
    out = generalize(seeds=(0,), n_goals=1, n_episodes=0, methods=["gmr-1", "spd-dmp"])
    assert set(out.tables["generalize"]["method"]) == {"spd-dmp"}
    assert "gmr-1" in out.notes["generalize_summary"]
    with pytest.raises(ValueError, match="supports_goal_switching"):
        generalize(seeds=(0,), n_goals=1, methods=["gmr-1"])


@pytest.mark.parametrize(
    "kwargs, match",
    [({"n_goals": 0}, "n_goals"), ({"n_episodes": -1}, "n_episodes"),
     ({"n_goals": "3"}, r"n_goals must be an integer >= 1; found '3' \(str\)"),
     ({"methods": ["spd-dmp", "spd-dmp"]}, "distinct"), ({"methods": ["nope"]}, "nope")],
)
def test_bad_arguments(kwargs, match):
    with pytest.raises(ValueError, match=match):
        generalize(seeds=(0,), **kwargs)


def test_command_line(tmp_path, capsys):
    out = tmp_path / "out"
    code = cli.main(["generalize", "--quick", "--n-goals", "2", "--n-episodes", "0",
                     "--out", str(out)])
    assert code == 0
    names = {p.name for p in out.iterdir()}
    assert {"generalize.csv", "generalize_summary.md", "generalize_paper_case.csv",
            "generalize_profiles.csv"} <= names
    if "generalize_ellipses.png" not in names:
        pytest.importorskip("matplotlib")
        raise AssertionError("figures missing")
    assert "generalize_non_spd.png" in names
    assert "generalize_paper_case" in capsys.readouterr().out
    assert cli.main(["generalize", "--n-goals", "0", "--out", str(tmp_path / "x")]) == 2
    assert "generalize" not in [n for n in cli._experiments(cli.build_parser(), [])]
