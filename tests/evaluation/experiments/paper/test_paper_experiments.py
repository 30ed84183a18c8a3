import numpy as np
import pandas as pd
import pytest

from evaluation import experiments as E
from evaluation.metrics import summary_columns
from evaluation.registry import run_experiment
from evaluation.report import format_table
from evaluation.settings import DMP_METHODS, PAPER_TABLE_I, Settings
from spd_envs import manifold

pytestmark = pytest.mark.integration

#: Columns that hold wall-clock times (excluded from reproducibility checks).
TIMING = ("_s_", "speedup", "_vs_spd_dmp")


def _untimed(df):
    keep = [c for c in df.columns if not (c.endswith("_s") or any(s in c for s in TIMING))]
    assert "method" in keep
    return df[keep]


def test_reproduce_tables(standins):
    result = E.reproduce(Settings.quick(), methods=["spd-dmp"], seeds=[0, 1])
    assert set(result.tables) == {"reproduce", "reproduce_per_time", "reproduce_profiles",
                                  "reproduce_episode"}
    table = result.tables["reproduce"]
    assert len(table) == 4  # method x setting x seed
    assert set(table["setting"]) == {"reproduce", "episode"}
    assert set(summary_columns()) <= set(table.columns)
    # an exact replay has no error, in reproduce and in the environment
    assert table[summary_columns()].abs().to_numpy().max() < 1e-12
    assert table["act_vs_reproduce_log_euclidean_max"].dropna().max() < 1e-12
    summary = result.summary["reproduce_summary"]
    assert list(summary["seeds"]) == [2, 2]
    profiles = result.tables["reproduce_profiles"]
    assert set(profiles["source"]) == {"demonstration", "reproduce", "episode"}


def test_goal_switch_d1_d2(standins):
    settings = Settings.quick()
    result = E.goal_switch(settings, methods=["spd-dmp"], seeds=[0])
    row = result.tables["goal_switch"].set_index("setting").loc["reproduce"]
    demo = E.demonstration(settings, 0)
    assert row["t_switch"] == pytest.approx(demo.t[round(0.5 * (demo.n_samples - 1))])
    assert row["d1_log_euclidean_distance_max"] < 1e-12
    assert row["goal_reached"]
    per_time = result.tables["goal_switch_per_time"]
    d2 = per_time[(per_time["distance"] == "d2") & (per_time["setting"] == "reproduce")]
    assert d2["time"].iloc[0] == pytest.approx(row["t_switch"])
    # the new goal is the last sample rotated by 90 degrees: the start, horizontal
    goal = E.rotate_goal(demo.X[-1], np.pi / 2)
    np.testing.assert_allclose(goal, demo.X[0], atol=1e-9)
    assert d2["log_euclidean_distance"].iloc[0] == pytest.approx(
        float(manifold.log_euclidean(demo.X[len(demo.X) // 2 - 0], goal)), rel=0.05)
    assert np.all(np.diff(d2["log_euclidean_distance"]) <= 1e-12)


def test_compare_table_i(standins):
    result = E.compare(Settings.quick(), seeds=[0, 3])
    table = result.tables["compare"]
    assert len(table) == 8 * 2
    assert list(result.summary["compare_summary"]["method"]) == [
        "gmr-1", "gmr-4", "gmr-7", "gmr-10", *DMP_METHODS]
    t1 = result.summary["compare_table_i"].set_index("method")
    assert list(t1.index) == list(result.summary["compare_summary"]["method"])
    baselines = list(DMP_METHODS[1:])
    # the paper has no times for the baselines: NaN (blank in print), ours measured
    assert t1.loc[baselines, ["paper_learning_s", "paper_reproduction_s",
                              "learning_speedup_vs_paper"]].isna().all().all()
    assert (t1.loc[baselines, ["learning_s", "reproduction_s"]] > 0).all().all()
    assert "nan" not in format_table(result.summary["compare_table_i"]).lower()
    for method, (learn, repro) in PAPER_TABLE_I.items():
        assert t1.loc[method, "paper_learning_s"] == learn
        assert t1.loc[method, "learning_speedup_vs_paper"] == pytest.approx(
            learn / t1.loc[method, "learning_s"])
        assert t1.loc[method, "reproduction_speedup_vs_paper"] == pytest.approx(
            repro / t1.loc[method, "reproduction_s"])
    assert t1.loc["spd-dmp", "learning_vs_spd_dmp"] == 1.0
    summary = result.summary["compare_summary"].set_index("method")
    assert summary.loc["spd-dmp", "goal_switching"]
    assert not summary.loc["gmr-4", "goal_switching"]
    timing = result.tables["compare_timing"]
    assert (timing["learning_s_min"] <= timing["learning_s_median"]).all()


def test_same_seed_same_tables(standins):
    a = E.compare(Settings.quick(), seeds=[1])
    b = E.compare(Settings.quick(), seeds=[1])
    for name in ("compare", "compare_per_time"):
        pd.testing.assert_frame_equal(a.tables[name], b.tables[name])
    pd.testing.assert_frame_equal(_untimed(a.summary["compare_table_i"]),
                                  _untimed(b.summary["compare_table_i"]))


def test_unknown_experiment_and_method():
    with pytest.raises(ValueError, match="experiment must be one of"):
        run_experiment("fig6")
    for spec in ("kmp", "dmp", "gmr-x", "spd-dmp-3"):
        with pytest.raises(ValueError, match="method spec must be a registered name"):
            E.make_policy(spec, Settings())


def test_real_methods_meet_their_targets():
    settings = Settings.quick()
    rep = E.reproduce(settings, seeds=[0]).tables["reproduce"]
    assert list(dict.fromkeys(rep["method"])) == list(DMP_METHODS)  # the default
    assert rep["log_euclidean_distance_mean"].max() <= 1e-4
    assert rep["act_vs_reproduce_log_euclidean_max"].dropna().max() <= 1e-8
    sw = E.goal_switch(settings, seeds=[0]).tables["goal_switch"]
    assert sw["goal_reached"].all()
    assert sw["d2_log_euclidean_distance_final"].max() <= 1e-3
    assert (sw["d2_non_spd_fraction"] == 0).all() and (sw["d2_min_eigenvalue"] > 0).all()
    assert sw["max_step_ratio"].max() <= 5.0
    cmp = E.compare(settings, seeds=[0], timing=False).summary["compare_summary"]
    errors = cmp.set_index("method")["log_euclidean_distance_mean"]
    gmr = errors[[f"gmr-{k}" for k in settings.gmr_states]].to_numpy()
    assert np.all(np.diff(gmr) < 0)
    assert errors["spd-dmp"] < gmr.min()


def test_backends_and_jobs_give_the_same_tables():
    settings = Settings.quick()
    one = E.compare(settings, seeds=[0, 1], timing=False)
    two = E.compare(settings, seeds=[0, 1], timing=False, n_jobs=2)
    pd.testing.assert_frame_equal(one.tables["compare"], two.tables["compare"])
    pytest.importorskip("distributed")
    from distributed import LocalCluster

    with LocalCluster(n_workers=2, threads_per_worker=1, processes=False,
                      dashboard_address="127.0.0.1:0") as cluster:
        on_dask = E.compare(settings, seeds=[0, 1], timing=False, backend="dask",
                            scheduler=cluster.scheduler_address)
    for name in ("compare", "compare_per_time"):
        pd.testing.assert_frame_equal(one.tables[name], on_dask.tables[name])


def test_episode_runs_in_the_demonstrations_setup(standins):
    settings = Settings(demo_params={"seed": 11, "force": "sinusoid",
                                     "env_kwargs": {"mass": 2.0}}, timing_repeat=1)
    result = E.reproduce(settings, methods=["spd-dmp"], seeds=[0])
    row = result.tables["reproduce"].set_index("setting").loc["episode"]
    # an exact replay under the same forces and mass retraces the recorded motion
    assert row["position_deviation_max"] < 1e-12
    demo = E.demonstration(settings, 0)
    assert demo.meta["seed"] == 11 and demo.meta["mass"] == 2.0
    episode = result.tables["reproduce_episode"]
    np.testing.assert_allclose(episode[["force_0", "force_1"]].to_numpy(), demo.forces)


def test_default_methods_and_one_dmp_tuning():
    settings = Settings(gmr_states=(2, 3), dmp_params={"alpha_z": 40.0, "whiten": True},
                        method_params={"cholesky-dmp": {"alpha_z": 30.0}})
    assert settings.default_methods("reproduce") == list(DMP_METHODS)
    assert settings.default_methods("goal-switch") == list(DMP_METHODS)
    assert settings.default_methods("compare") == ["gmr-2", "gmr-3", *DMP_METHODS]
    assert E.method_names(settings) == settings.default_methods("compare")
    assert settings.default_methods("lasa") == [*DMP_METHODS, "gmr-4", "gmr-7", "gmr-10"]
    with pytest.raises(ValueError, match="experiment must be .*found 'bench'"):
        settings.default_methods("bench")
    # SPD-DMP's gains go to every DMP (what it alone takes, whiten, does not);
    # method_params of a baseline come on top
    assert E.make_policy("spd-dmp", settings).get_params()["whiten"] is True
    assert E.make_policy("euclidean-dmp", settings).alpha_z == 40.0
    assert E.make_policy("log-euclidean-dmp", settings).alpha_z == 40.0
    assert E.make_policy("cholesky-dmp", settings).alpha_z == 30.0
    assert "alpha_z" not in E.policy_params("gmr-4", settings)


def test_an_episode_the_environment_stops_is_a_row_not_a_crash():
    # switched early, the entry-wise DMP leaves the cone: the environment refuses it
    early = Settings(switch_fraction=0.3, timing_repeat=1)
    rows = E.goal_switch(early, methods=["euclidean-dmp", "log-euclidean-dmp"],
                         seeds=[0]).tables["goal_switch"].set_index(["method", "setting"])
    stopped = rows.loc[("euclidean-dmp", "episode"), "status"]
    assert stopped.startswith("episode stopped: action must have eigenvalues in [10, 1000]")
    assert rows.loc[("euclidean-dmp", "reproduce"), "d2_non_spd_fraction"] > 0.1
    assert rows.loc[("euclidean-dmp", "reproduce"), "d2_min_eigenvalue"] < 0
    assert np.isfinite(rows.loc[("euclidean-dmp", "reproduce"), "max_step_ratio"])
    assert (rows.loc["log-euclidean-dmp", "status"] == "ok").all()
    # an environment whose bounds the demonstration itself violates stops every episode
    soft = E.reproduce(Settings(env_params={"min_stiffness": 150.0}), methods=["spd-dmp"],
                       seeds=[0]).summary["reproduce_summary"].set_index("setting")
    assert soft.loc["reproduce", "status"] == "ok"
    assert soft.loc["episode", "status"].startswith("episode stopped")
    assert np.isnan(soft.loc["episode", "log_euclidean_distance_mean"])
