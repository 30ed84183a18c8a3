"""spd-eval contact: the variability-stiffness demonstrations, refusals counted, the
table and figure of a reduced run."""

import math

import numpy as np
import pytest

pytest.importorskip("mujoco")

from evaluation import registry  # noqa: E402
from evaluation.experiments.contact import runner as ce  # noqa: E402
from evaluation.experiments.contact import trials  # noqa: E402
from spd_envs.robot.surface_slide import PandaSurfaceSlideEnv, surface_frame  # noqa: E402


def test_variability_stiffness_is_the_regularized_inverse_covariance():
    rng = np.random.default_rng(0)
    motions = np.zeros((6, 4, 3))
    motions[:, :, 2] = rng.normal(0.0, 0.01, (6, 4))  # spread along z only
    k = ce.variability_stiffness(motions, 300.0, 2000.0, 0.002)
    var = motions[:, :, 2].var(axis=0, ddof=1)
    np.testing.assert_allclose(k[:, 2, 2], 300.0 + 1700.0 * 0.002**2 / (var + 0.002**2))
    np.testing.assert_allclose(k[:, 0, 0], 2000.0)
    np.testing.assert_allclose(k[:, 0, 2], 0.0, atol=1e-9)


def test_slide_demonstrations_are_soft_along_the_normal_and_stiff_along_the_surface():
    times = 0.04 * np.arange(75)
    demos = ce.slide_demonstrations(0, times)
    assert len(demos) == 6 and all(d.X.shape == (75, 3, 3) for d in demos)
    frame = surface_frame(ce.DEMO_ANGLE)
    t_dir, b_dir, n_dir = frame.T
    mid = demos[0].X[45]  # mid-slide
    assert n_dir @ mid @ n_dir < 500.0
    assert b_dir @ mid @ b_dir == pytest.approx(2000.0, rel=1e-6)
    assert t_dir @ mid @ t_dir > 1000.0
    again = ce.slide_demonstrations(0, times)
    np.testing.assert_array_equal(again[3].X, demos[3].X)
    assert not np.array_equal(ce.slide_demonstrations(1, times)[3].X, demos[3].X)


def test_refused_actions_are_counted_and_the_last_one_held():
    env = PandaSurfaceSlideEnv()
    profile = np.repeat((800.0 * np.eye(3))[None], env.horizon, axis=0)
    profile[10] = np.diag([800.0, -5.0, 800.0])
    profile[11] = 5000.0 * np.eye(3)
    out = ce.run_profile(env, profile, math.radians(45), 0.0)
    assert out["refused"] == 2
    assert set(out) >= {"success", "in_band_fraction", "tangential_rmse", "peak_normal_force"}
    profile[0] = np.full((3, 3), np.nan)
    assert ce.run_profile(env, profile, math.radians(45), 0.0)["first_refused"]


def test_reduced_run_gives_every_row_and_the_figure(monkeypatch, tmp_path):
    monkeypatch.setattr(ce, "QUICK_CONSTANT_GRID", (300.0,))
    monkeypatch.setattr(ce, "QUICK_AXIS_GRID", (2000.0,))
    result = registry.run_experiment("contact", methods=["spd-dmp"], seeds=[0], quick=True)
    summary = result.summary["contact"]
    assert list(summary["method"]) == ["spd-dmp", *ce.REFERENCES]
    episodes = result.tables["contact_episodes"]
    assert set(episodes["setting"]) == {"demonstrated", "new angle"}
    assert (episodes["refused"] == 0).all()
    row = summary.set_index("method").loc["task-aligned"]
    assert row["success demonstrated"] == 1.0 and row["success new angle"] == 1.0
    assert summary.set_index("method").loc["constant stiff", "success demonstrated"] == 0.0
    import matplotlib

    matplotlib.use("Agg")
    from evaluation.plots import write_figures

    peg_summary = result.summary["contact_peg"].set_index("method")
    assert list(peg_summary.index) == ["spd-dmp", *ce.REFERENCES]
    peg_episodes = result.tables["contact_peg_episodes"]
    assert set(peg_episodes["setting"]) == {"demonstrated", "new angle"}
    assert peg_episodes["misalignment_mm"].between(8.0, 10.0).all()
    # as measured on the environment: the hole-aligned stiffness inserts, 2000 I and
    # 300 I do not; the learned profile inserts in the demonstrated setting
    assert peg_summary.loc["task-aligned", "success demonstrated"] == 1.0
    assert peg_summary.loc["constant stiff", "success demonstrated"] == 0.0
    assert peg_summary.loc["constant soft", "success demonstrated"] == 0.0
    assert peg_summary.loc["spd-dmp", "success demonstrated"] == 1.0
    files = write_figures("contact", result.tables, tmp_path)
    assert [p.name for p in files] == ["contact_forces.png", "contact_peg.png"]
    assert all(p.stat().st_size > 0 for p in files)


def test_peg_demonstrations_are_compliant_across_the_hole_and_stiff_along_it():
    from evaluation.experiments.contact import peg
    from spd_envs.robot.peg_in_hole import hole_frame

    times = 0.04 * np.arange(75)
    demos = peg.peg_demonstrations(0, times)
    assert len(demos) == 6 and all(d.X.shape == (75, 3, 3) for d in demos)
    u, v, a = hole_frame(peg.DEMO_TILT).T
    for k in (0, 40, 74):
        x = demos[2].X[k]
        assert a @ x @ a > 1900.0
        assert 300.0 < u @ x @ u < 400.0 and 300.0 < v @ x @ v < 400.0
    np.testing.assert_array_equal(peg.peg_demonstrations(0, times)[1].X, demos[1].X)
    assert not np.array_equal(peg.peg_demonstrations(1, times)[1].X, demos[1].X)
    offsets = peg.peg_misalignments(0, 3)
    assert offsets == peg.peg_misalignments(0, 3) != peg.peg_misalignments(0, 3, stream=1)


def test_goal_switch_runs_only_where_the_method_supports_it():
    from evaluation.settings import Settings

    conditions = [("goal switch", ce.NEW_ANGLES[-1], 0.0)]
    ss = np.random.SeedSequence(0)
    rows, _, _ = trials.method_trial(ss, task=ce.SLIDE, spec="start-conditioned", seed=0,
                                     settings=Settings.default(), conditions=conditions)
    assert rows == []
    rows, _, _ = trials.method_trial(ss, task=ce.SLIDE, spec="spd-dmp", seed=0,
                                     settings=Settings.default(), conditions=conditions)
    assert [r["setting"] for r in rows] == ["goal switch"] and rows[0]["goal_used"]


def test_a_reference_is_run_once_and_reported_under_every_seed():
    # its episodes do not depend on the seed: the premise of running it once
    conditions = [("demonstrated", ce.DEMO_ANGLE, 0.01)]
    ss = np.random.SeedSequence(0)
    runs = [trials.constant_trial(ss, task=ce.SLIDE, name="constant soft",
                                  stiffness=300.0 * np.eye(3), seed=s, conditions=conditions)
            for s in (0, 1)]
    rows = [[{k: v for k, v in r.items() if k != "seed"} for r in run[0]] for run in runs]
    assert rows[0] == rows[1]
    relabelled = ce._for_seed(runs[0], 7)
    assert [r["seed"] for r in relabelled[0] + relabelled[1]] == [7] * (
        len(runs[0][0]) + len(runs[0][1]))
    assert relabelled[2]["seed"] == 7 and runs[0][0][0]["seed"] == 0
