import json

import numpy as np
import pandas as pd
import pytest
from helpers import ROOT

from evaluation.bench import study as bench
from evaluation.settings import DMP_METHODS

pytestmark = pytest.mark.integration

TIMED = ["_s_median", "_s_min", "_s_max", "_s_cpu_median", "_page_faults", "_repeat"]
COLUMNS = {
    "bench_targets": ["target", "case", "measured", "limit", "unit", "met"],
    "bench_methods": ["method", "model", "n_states", "T", "m", "status"]
    + [f"{op}{s}" for op in ("learning", "reproduction") for s in TIMED],
    "bench_table_one": ["method", "paper_learning_s", "learning_s", "learning_speedup_vs_paper",
                        "paper_reproduction_s", "reproduction_s",
                        "reproduction_speedup_vs_paper", "reproduction_vs_spd_dmp"],
    "bench_scaling_T": ["method", "T", "m", "learning_s_median", "reproduction_s_median"],
    "bench_scaling_m": ["method", "T", "m", "learning_s_median", "reproduction_s_median"],
    "bench_scaling_B": ["method", "B", "batched", "T", "reproduction_s_median",
                        "reproduction_s_per_goal"],
    "bench_slopes": ["method", "operation", "variable", "sizes", "slope", "slope_two_largest",
                     "slope_two_largest_cpu"],
    "bench_env": ["case", "steps_per_episode", "step_s_median", "step_s_min", "step_s_max"],
    "bench_vector_env": ["num_envs", "vector_steps_per_s", "sync_steps_per_s", "speedup"],
    "bench_memory": ["case", "peak_rss_mib", "rss_before_case_mib", "tracemalloc_peak_mib",
                     "rss_source"],
    "bench_sds_rm": ["method", "n_demos", "n_samples", "fit_s_median", "reproduce_s_median",
                     "act_1000_s_median"],
    "bench_machine": ["item", "value"],
}


@pytest.fixture(scope="module")
def quick(tmp_path_factory):
    out = tmp_path_factory.mktemp("bench") / "out"
    return bench.run_bench(quick=True, out=out), out


def test_quick_bench_tables_and_files(quick):
    tables, out = quick
    assert list(tables) == list(COLUMNS)
    names = {p.name for p in out.iterdir()}
    for name, columns in COLUMNS.items():
        assert set(columns) <= set(tables[name].columns), name
        assert {f"{name}.csv", f"{name}.md"} <= names
        back = pd.read_csv(out / f"{name}.csv")
        assert list(back.columns) == list(tables[name].columns)
        assert len(back) == len(tables[name]) > 0
    assert {"bench.md", "bench_scaling.png", "run.json"} <= names
    record = json.loads((out / "run.json").read_text())
    assert record["command"] == "spd-eval bench" and record["quick"] is True
    assert "bench_scaling.png" in record["files"]


def test_quick_bench_rows_cover_the_configuration(quick):
    tables, _ = quick
    cfg = bench.BenchConfig.quick()
    methods_ = tables["bench_methods"]["method"].tolist()
    assert methods_ == bench.default_methods(cfg)
    # compare's order: the GMM/GMR, then the four DMPs
    assert methods_[: len(cfg.states) + 4] == [f"gmr-{k}" for k in cfg.states] + list(DMP_METHODS)
    assert (tables["bench_methods"]["status"] == "ok").all()
    scaling_t = tables["bench_scaling_T"]
    assert sorted(set(scaling_t["T"])) == list(cfg.samples)
    assert set(scaling_t["method"]) == (
        {f"gmr-{cfg.scaling_states}"} | set(methods_) - {f"gmr-{k}" for k in cfg.states})
    assert sorted(set(tables["bench_scaling_m"]["m"])) == list(cfg.sizes)
    scaling_b = tables["bench_scaling_B"]
    assert scaling_b.loc[scaling_b["batched"], "B"].tolist() == list(cfg.batches)
    assert scaling_b.loc[~scaling_b["batched"], "B"].tolist() == [1]
    # one "linear growth in T" row per slope in T (learning and reproduction per method)
    slopes_t = int((tables["bench_slopes"]["variable"] == "T").sum())
    assert slopes_t == 2 * len(set(scaling_t["method"]))
    assert len(tables["bench_targets"]) == len(bench.TARGETS) + slopes_t
    table_one = tables["bench_table_one"].set_index("method")
    assert table_one.loc["spd-dmp", "paper_learning_s"] == 0.0941
    assert table_one.loc["spd-dmp", "reproduction_vs_spd_dmp"] == 1.0
    items = set(tables["bench_machine"]["item"])
    assert {"cpu_model", "logical_cpus", "numpy"} <= items
    vector = tables["bench_vector_env"]
    assert vector["num_envs"].tolist() == list(cfg.vector_envs)
    assert np.allclose(vector["speedup"], vector["vector_steps_per_s"] / vector["sync_steps_per_s"])


def test_a_speed_up_target_is_met_from_above():
    tables = {
        "bench_methods": pd.DataFrame({"method": ["spd-dmp"], "learning_s_median": [1e-3],
                                       "reproduction_s_median": [1e-3]}),
        "bench_scaling_B": pd.DataFrame({"B": [1000], "batched": [True],
                                         "reproduction_s_median": [0.5]}),
        "bench_env": pd.DataFrame({"case": ["raw 2-DoF"], "step_s_median": [1e-5]}),
        "bench_vector_env": pd.DataFrame({"num_envs": [256], "speedup": [31.0]}),
        "bench_slopes": pd.DataFrame(),
    }
    targets = bench._targets(tables, bench.BenchConfig()).set_index("target")
    assert targets.loc["vectorized environment, 256 envs, steps/s over sync", "met"]
    assert targets.loc["SPD-DMP fit, 400 samples 2x2", "met"]
    tables["bench_vector_env"]["speedup"] = 29.0
    targets = bench._targets(tables, bench.BenchConfig()).set_index("target")
    assert not targets.loc["vectorized environment, 256 envs, steps/s over sync", "met"]
    assert pd.isna(targets.loc["Euclidean DMP fit, 400 samples 2x2", "met"])  # not run
    tables["bench_vector_env"] = pd.DataFrame({"num_envs": [16], "speedup": [4.6]})
    vector = bench._targets(tables, bench.BenchConfig()).set_index("target").loc[
        "vectorized environment, 256 envs, steps/s over sync"]
    assert pd.isna(vector["met"]) and "N=256" in vector["case"]  # --quick measures N=16 only


def test_loglog_slope_recovers_the_exponent():
    x = np.array([10.0, 100.0, 1000.0])
    assert bench.loglog_slope(x, 3.0 * x**1.5) == pytest.approx(1.5)
    assert np.isnan(bench.loglog_slope([1.0], [2.0]))


def test_main_prints_tables_and_rejects_a_foreign_folder(tmp_path, capsys):
    foreign = tmp_path / "foreign"
    foreign.mkdir()
    (foreign / "keep.txt").write_text("not a bench folder")
    assert bench.main(["--quick", "--out", str(foreign)]) == 2
    assert (foreign / "keep.txt").exists()
    assert bench.main(["--bogus"]) == 2
    capsys.readouterr()


def test_spd_eval_bench_is_dispatched_to_the_bench(capsys):
    from evaluation import cli

    assert cli.main(["bench", "--help"]) == 0
    assert "spd-eval bench" in capsys.readouterr().out
    assert cli.main(["bench", "--bogus"]) == 2
    assert "bench" in cli.build_parser().format_help()


def test_peak_rss_is_read_in_kib():
    kib, source = bench.peak_rss_kib()
    assert source in {"VmHWM", "ru_maxrss"}
    assert 10 * 1024 < kib < 64 * 1024**2  # between 10 MiB and 64 GiB for a Python process


def test_module_entry_points_of_the_benchmarks(capsys):
    import importlib
    import subprocess
    import sys

    root = ROOT
    run = subprocess.run([sys.executable, "-m", "evaluation.bench", "--help"], cwd=root,
                         capture_output=True, text=True)
    assert run.returncode == 0 and "usage: spd-eval bench" in run.stdout, run.stderr
    for name in ("geometry", "methods", "env", "runs", "startup"):
        module = importlib.import_module(f"evaluation.bench.{name}")
        with pytest.raises(SystemExit) as exit_:
            module.main(["--help"])
        assert exit_.value.code == 0
        assert f"usage: python -m evaluation.bench.{name}" in capsys.readouterr().out


def test_environment_step_timing_excludes_the_reset():
    from evaluation.bench.env import time_steps
    from spd_envs import MassSpringDamperEnv

    env = MassSpringDamperEnv(horizon=20)
    resets = []
    reset = env.reset
    env.reset = lambda **kw: (resets.append(kw), reset(**kw))[1]
    actions = np.stack([np.diag([300.0, 100.0])] * 20)
    t = time_steps(env, actions, repeats=3, warmup=1, seed=5)
    assert resets == [{"seed": 5}] * 4 and t.number == 20 and len(t.times) == 3
    assert 0 < t.min <= t.median <= t.max < 1e-2


def test_method_benchmarks_print_their_figures(capsys):
    from evaluation.bench import methods as bench_methods

    rows = bench_methods.benchmark_gmr(states=(1, 2), repeats=1)
    assert [r["n_states"] for r in rows] == [1, 2]
    out = bench_methods.benchmark_dmp(repeats=1, batch=3)
    assert out["error_mean"] <= 1e-4 and out["switch_end_distance"] <= 1e-3
    assert "target <= 2 ms" in capsys.readouterr().out


def test_quick_bench_checks_the_sds_rm_targets(quick):
    tables, _ = quick
    row = tables["bench_sds_rm"].iloc[0]
    assert (row["method"], row["n_demos"], row["n_samples"]) == ("sds-rm", 4, 1000)
    targets = tables["bench_targets"].set_index("target")
    for name, column in (("SDS-RM fit, 4 x 1000 samples 2x2", "fit_s_median"),
                         ("SDS-RM rollout, 1000 steps", "reproduce_s_median")):
        assert targets.loc[name, "measured"] == row[column] > 0
        assert targets.loc[name, "met"] == (row[column] <= bench.TARGETS[name][0])


def test_sds_rm_benchmark_entry_point(capsys):
    from evaluation.bench import sds_rm

    with pytest.raises(SystemExit) as exit_:
        sds_rm.main(["--help"])
    assert exit_.value.code == 0
    assert "usage: python -m evaluation.bench.sds_rm" in capsys.readouterr().out
    assert sds_rm.main(["--repeat", "1"]) == 0
    out = capsys.readouterr().out
    assert "sds-rm, synthetic: 4 x 1000 samples" in out and "target <= 20 ms" in out
    a, b = sds_rm.synthetic_demos(seed=3), sds_rm.synthetic_demos(seed=3)
    assert all(np.array_equal(x.X, y.X) for x, y in zip(a, b))


def test_the_startup_benchmark_prints_its_medians(capsys, tmp_path):
    from evaluation.bench import startup

    assert startup.main(["--repeat", "1", "--against", str(startup.HERE)]) == 0
    out = capsys.readouterr().out
    assert "python -m evaluation --help: 1 fresh interpreters per tree" in out
    assert "this tree: median" in out and "ratio of the medians" in out
    with pytest.raises(SystemExit):
        startup.main(["--against", str(tmp_path)])
    assert "must be a source tree holding evaluation/" in capsys.readouterr().err
