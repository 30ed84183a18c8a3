import dataclasses
import json
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import pandas as pd
import pytest
from helpers import ROOT

from evaluation import cli, plots, registry, report
from evaluation.metrics import summary_columns
from evaluation.parallel import MissingExtraError

pytestmark = pytest.mark.integration

TABLES = {
    "reproduce": ["reproduce", "reproduce_per_time", "reproduce_profiles", "reproduce_episode",
                  "reproduce_summary"],
    "goal-switch": ["goal_switch", "goal_switch_per_time", "goal_switch_profiles",
                    "goal_switch_summary"],
    "compare": ["compare", "compare_per_time", "compare_timing", "compare_summary",
                "compare_table_i"],
}
FIGURES = ["fig1_reproduce_ellipses", "fig2_reproduce_distances", "fig3_goal_switch_ellipses",
           "fig4_goal_switch_distances", "fig5_compare_errors"]


def _untimed(df):
    return df[[c for c in df.columns
               if not (c.endswith("_s") or "_s_" in c or "speedup" in c or "_vs_spd_dmp" in c)]]


def test_quick_run_writes_everything(tmp_path, capsys, standins):
    out = tmp_path / "results"
    assert cli.main(["--quick", "--out", str(out), "--format", "csv", "markdown", "latex"]) == 0
    names = {p.name for p in out.iterdir()}
    for tables in TABLES.values():
        for name in tables:
            assert f"{name}.csv" in names
            # Markdown and LaTeX for the summaries only, not for the tidy tables
            summary = name.endswith("_summary") or name == "compare_table_i"
            assert ({f"{name}.md", f"{name}.tex"} <= names) == summary
    assert "one job at a time" in (out / "compare_table_i.md").read_text()
    for stem in FIGURES:
        assert (out / f"{stem}.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    record = json.loads((out / "run.json").read_text())
    assert record["experiments"] == ["reproduce", "goal-switch", "compare"]
    assert record["seeds"] == [0] and record["quick"] is True
    assert record["settings"]["gmr_states"] == [1, 4, 7, 10]
    assert record["machine"]["cpu_model"] and "numpy" in record["versions"]
    assert sorted(record["files"]) == sorted(names - {"run.json"})
    captured = capsys.readouterr()
    for name in ("reproduce_summary", "goal_switch_summary", "compare_summary",
                 "compare_table_i"):
        assert f"## {name}" in captured.out
    assert "one job at a time" in captured.out
    # not a terminal: progress lines only, each saying what runs and how far
    assert captured.err and all(
        re.fullmatch(r"(reproduce|goal-switch|compare): \d+/\d+ trials done, .* elapsed.*", line)
        for line in captured.err.splitlines()), captured.err
    compare = pd.read_csv(out / "compare.csv")
    assert list(compare.columns[:4]) == ["method", "model", "n_states", "seed"]
    assert set(summary_columns()) <= set(compare.columns)
    assert len(compare) == 8  # GMM/GMR with 1, 4, 7, 10 states and the four DMPs


def test_same_seed_same_tables(tmp_path, standins, capsys):
    a, b = tmp_path / "a", tmp_path / "b"
    for out in (a, b):
        assert cli.main(["compare", "goal-switch", "--quick", "--seeds", "4", "--no-plots",
                         "--out", str(out)]) == 0
    for csv in sorted(a.glob("*.csv")):
        left, right = pd.read_csv(csv), pd.read_csv(b / csv.name)
        pd.testing.assert_frame_equal(_untimed(left), _untimed(right))
    assert not list(a.glob("*.png")) and not list(a.glob("reproduce*"))


def test_rerun_replaces_an_earlier_output(tmp_path, standins, capsys):
    out = tmp_path / "results"
    assert cli.main(["reproduce", "--quick", "--no-plots", "--out", str(out)]) == 0
    assert cli.main(["compare", "--quick", "--no-plots", "--out", str(out)]) == 0
    assert not (out / "reproduce.csv").exists() and (out / "compare.csv").exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["results"]


@pytest.mark.parametrize("argv", [
    ["fig6"],
    ["reproduce", "compares"],
    ["--n-jobs", "0"],
    ["--n-jobs", "two"],
    ["--seeds", "-1"],
    ["--seeds", "1", "1"],
    ["--backend", "spark"],
    ["--scheduler", "tcp://127.0.0.1:8786"],
    ["--format", "html"],
])
def test_bad_arguments_exit_2_and_write_nothing(tmp_path, argv, capsys):
    out = tmp_path / "results"
    assert cli.main([*argv, "--quick", "--out", str(out)]) == 2
    assert list(tmp_path.iterdir()) == []
    err = capsys.readouterr().err
    assert "usage: spd-eval" in err and "error:" in err


def test_unwritable_or_foreign_output_folder(tmp_path, capsys):
    blocker = tmp_path / "file.txt"
    blocker.write_text("not a folder")
    assert cli.main(["--quick", "--out", str(blocker / "results")]) == 2
    assert "cannot be written" in capsys.readouterr().err
    mine = tmp_path / "thesis"
    mine.mkdir()
    (mine / "chapter1.tex").write_text("x")
    assert cli.main(["--quick", "--out", str(mine)]) == 2
    assert "not an spd-eval output folder" in capsys.readouterr().err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["file.txt", "thesis"]
    assert [p.name for p in mine.iterdir()] == ["chapter1.tex"]


def test_failing_experiment_leaves_nothing(tmp_path, monkeypatch, capsys, standins):
    def boom(*args, **kwargs):
        raise RuntimeError("the cluster went away")

    failing = dataclasses.replace(registry.experiment("compare"), func_hook=boom)
    monkeypatch.setitem(registry._EXPERIMENTS, "compare", failing)
    assert cli.main(["--quick", "--no-plots", "--out", str(tmp_path / "results")]) == 1
    assert list(tmp_path.iterdir()) == []
    assert "no output written" in capsys.readouterr().err


def test_missing_extras_still_write_csv(tmp_path, monkeypatch, capsys, standins):
    def no(*args, **kwargs):
        raise MissingExtraError("needs an extra; pip install 'spd-dmp[x]'")

    monkeypatch.setattr(report.tables, "to_markdown", no)
    monkeypatch.setattr(plots, "require_matplotlib", no)
    out = tmp_path / "results"
    assert cli.main(["compare", "--quick", "--out", str(out)]) == 0
    names = {p.name for p in out.iterdir()}
    assert {"compare.csv", "compare_per_time.csv", "compare_table_i.csv", "run.json"} <= names
    assert not any(n.endswith((".md", ".png")) for n in names)
    captured = capsys.readouterr()
    assert captured.err.count("spd-dmp[x]") == 1
    assert "compare_table_i" in captured.out  # plain-text tables instead


def test_dask_backend_without_distributed(monkeypatch, tmp_path, capsys):
    import evaluation.parallel as parallel

    def missing(backend, scheduler=None):
        raise MissingExtraError("the dask backend needs dask.distributed; pip install "
                                "'spd-dmp[dask]'")

    monkeypatch.setattr(parallel, "check_backend", missing)
    assert cli.main(["--backend", "dask", "--out", str(tmp_path / "r")]) == 2
    assert "spd-dmp[dask]" in capsys.readouterr().err
    assert list(tmp_path.iterdir()) == []


def test_an_unreachable_dask_scheduler_is_a_usage_error(tmp_path, capsys):
    pytest.importorskip("distributed")
    import socket

    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        port = sock.getsockname()[1]
    out = tmp_path / "r"
    argv = ["--quick", "--backend", "dask", "--scheduler", f"tcp://127.0.0.1:{port}"]
    assert cli.main([*argv, "--out", str(out)]) == 2
    assert "cannot reach the Dask scheduler" in capsys.readouterr().err
    assert list(tmp_path.iterdir()) == []


def test_module_entry_point():
    run = subprocess.run([sys.executable, "-m", "evaluation", "--help"], cwd=ROOT,
                         capture_output=True, text=True)
    assert run.returncode == 0
    for option in ("--out", "--seeds", "--n-jobs", "--backend", "--scheduler", "--format",
                   "--no-plots", "--quick"):
        assert option in run.stdout
    bad = subprocess.run([sys.executable, "-m", "evaluation", "nope"], cwd=ROOT,
                         capture_output=True, text=True)
    assert bad.returncode == 2 and "unknown experiment" in bad.stderr


def test_quick_run_meets_the_spd_dmp_targets(tmp_path, capsys):
    out = tmp_path / "results"
    assert cli.main(["--quick", "--no-plots", "--out", str(out)]) == 0
    rep = pd.read_csv(out / "reproduce.csv")
    assert (rep["log_euclidean_distance_mean"] <= 1e-4).all()
    sw = pd.read_csv(out / "goal_switch.csv")
    assert (sw["d2_log_euclidean_distance_final"] <= 1e-3).all() and sw["goal_reached"].all()
    cmp = pd.read_csv(out / "compare_summary.csv").set_index("method")
    assert cmp.loc["spd-dmp", "log_euclidean_distance_mean"] <= 1e-4
    assert cmp.loc["gmr-10", "log_euclidean_distance_mean"] < cmp.loc[
        "gmr-1", "log_euclidean_distance_mean"]


def test_dask_scheduler_gives_the_loky_tables(tmp_path, standins, capsys):
    pytest.importorskip("distributed")
    from distributed import LocalCluster

    common = ["compare", "goal-switch", "--quick", "--no-plots", "--seeds", "0", "2"]
    assert cli.main([*common, "--n-jobs", "1", "--out", str(tmp_path / "loky")]) == 0
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=False,
                      dashboard_address="127.0.0.1:0") as cluster:
        assert cli.main([*common, "--backend", "dask", "--scheduler",
                         cluster.scheduler_address, "--out", str(tmp_path / "dask")]) == 0
    record = json.loads((tmp_path / "dask" / "run.json").read_text())
    assert record["backend"] == "dask" and record["scheduler"].startswith("inproc://")
    for name in ("compare", "compare_per_time", "goal_switch", "goal_switch_per_time"):
        pd.testing.assert_frame_equal(pd.read_csv(tmp_path / "loky" / f"{name}.csv"),
                                      pd.read_csv(tmp_path / "dask" / f"{name}.csv"))


def test_a_folder_with_a_foreign_run_json_is_refused_and_kept(tmp_path, capsys):
    proj = tmp_path / "proj"
    proj.mkdir()
    (proj / "run.json").write_text("{}\n")
    (proj / "important.py").write_text("x\n")
    assert cli.main(["--quick", "--no-plots", "reproduce", "--out", str(proj)]) == 2
    assert "does not list the files spd-eval wrote" in capsys.readouterr().err
    assert (proj / "important.py").read_text() == "x\n"


def test_files_added_to_an_earlier_output_are_kept(tmp_path, standins, capsys):
    out = tmp_path / "results"
    assert cli.main(["reproduce", "--quick", "--no-plots", "--out", str(out)]) == 0
    (out / "analysis.ipynb").write_text("mine")
    assert cli.main(["compare", "--quick", "--no-plots", "--out", str(out)]) == 2
    assert "analysis.ipynb" in capsys.readouterr().err
    assert (out / "analysis.ipynb").read_text() == "mine" and (out / "reproduce.csv").exists()


_SLOW_RUN = """
import sys, time
from evaluation import cli, registry
registry.run_experiment = lambda *args, **kwargs: time.sleep(60)
sys.exit(cli.main(["reproduce", "--quick", "--no-plots", "--out", sys.argv[1]]))
"""


def test_sigterm_cleans_up_and_a_concurrent_run_fails_fast(tmp_path, capsys):
    out = tmp_path / "results"
    proc = subprocess.Popen([sys.executable, "-c", _SLOW_RUN, str(out)], cwd=ROOT,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        deadline = time.monotonic() + 60
        while not list(tmp_path.glob(".results.partial-*")):
            assert proc.poll() is None and time.monotonic() < deadline, proc.communicate()
            time.sleep(0.05)
        # a second run into the same folder, while the first one writes it
        assert cli.main(["reproduce", "--quick", "--no-plots", "--out", str(out)]) == 2
        assert f"another spd-eval run (process {proc.pid})" in capsys.readouterr().err
        proc.send_signal(signal.SIGTERM)
        _, err = proc.communicate(timeout=60)
    finally:
        proc.kill()
    assert proc.returncode == 143, err
    assert "terminated (SIGTERM); no output written" in err
    assert list(tmp_path.iterdir()) == []


def test_methods_lists_the_registry_and_bad_specs_exit_2(tmp_path, capsys):
    assert cli.main(["--methods"]) == 0
    listing = capsys.readouterr().out
    assert re.search(r"^spd-dmp +SPD-DMP ", listing, re.M) and "gmr-<n_states>" in listing
    out = tmp_path / "results"
    for argv, message in ((["--methods", "dmp"], "method spec must be a registered name"),
                          (["--methods", "spd-dmp", "spd-dmp"], "--methods must be distinct"),
                          (["--methods", "spd-dmp", "compare"], "name the experiments before")):
        assert cli.main([*argv, "--quick", "--out", str(out)]) == 2
        assert message in capsys.readouterr().err
    assert list(tmp_path.iterdir()) == []


def test_chosen_methods_are_run_and_recorded(tmp_path, standins, capsys):
    out = tmp_path / "results"
    assert cli.main(["compare", "--methods", "spd-dmp", "gmr-3", "--quick", "--no-plots",
                     "--out", str(out)]) == 0
    assert pd.read_csv(out / "compare.csv")["method"].tolist() == ["spd-dmp", "gmr-3"]
    record = json.loads((out / "run.json").read_text())
    assert record["methods"] == ["spd-dmp", "gmr-3"]
    assert set(record["method_params"]) == {"spd-dmp", "gmr-3"}


def test_ctrl_c_says_interrupted(tmp_path, monkeypatch, capsys, standins):
    # before: "spd-eval: ; no output written" (a bare KeyboardInterrupt has no message)
    def interrupt(*args, **kwargs):
        raise KeyboardInterrupt

    stopped = dataclasses.replace(registry.experiment("compare"), func_hook=interrupt)
    monkeypatch.setitem(registry._EXPERIMENTS, "compare", stopped)
    assert cli.main(["--quick", "--no-plots", "--out", str(tmp_path / "results")]) == 130
    assert "spd-eval: interrupted; no output written" in capsys.readouterr().err
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("argv, message", [
    (["compare", "--methods", "gmr-0"], "'gmr-0': n_states must be an integer >= 1"),
    (["compare", "--methods", "sds-rm-0"], "'sds-rm-0': n_components must be"),
    (["adapt", "--learners", "pibb", "pibb"], "--learners must be distinct"),
])
def test_usage_errors_found_by_the_methods_and_options_exit_2_before_any_work(
        tmp_path, monkeypatch, capsys, argv, message):
    # before: exit 1 with a traceback after the run had started
    def never(*args, **kwargs):
        raise AssertionError("the experiment ran")

    for name in ("compare", "adapt"):
        monkeypatch.setitem(registry._EXPERIMENTS, name,
                            dataclasses.replace(registry.experiment(name), func_hook=never))
    assert cli.main([*argv, "--quick", "--out", str(tmp_path / "results")]) == 2
    assert message in capsys.readouterr().err
    assert list(tmp_path.iterdir()) == []


def test_rlasa_without_the_lasa_extra_exits_2_before_any_work(tmp_path, monkeypatch, capsys):
    from evaluation.datasets import lasa

    def missing():
        raise ImportError("the LASA handwriting dataset needs the optional extra 'lasa'")

    monkeypatch.setattr(lasa, "_dataset_module", missing)
    assert cli.main(["rlasa", "--quick", "--out", str(tmp_path / "results")]) == 2
    assert "optional extra 'lasa'" in capsys.readouterr().err
    assert list(tmp_path.iterdir()) == []


def test_a_mount_point_is_refused_before_the_run(tmp_path, monkeypatch, capsys):
    # before: the whole job ran, then os.replace failed with [Errno 16] and the results
    # stayed in a hidden .NAME.partial-* folder
    mount = tmp_path / "mnt"
    mount.mkdir()
    real = report.output.os.path.ismount
    monkeypatch.setattr(report.output.os.path, "ismount", lambda p: Path(p) == mount or real(p))
    assert cli.main(["--quick", "--out", str(mount)]) == 2
    assert "is a mount point" in capsys.readouterr().err
    assert list(tmp_path.iterdir()) == [mount]


def test_a_folder_that_cannot_be_replaced_keeps_the_output_visible(tmp_path, monkeypatch,
                                                                  capsys, standins):
    # before: a raw OSError [Errno 16], "no output written", the results in a hidden
    # .NAME.partial-* folder
    out = tmp_path / "results"
    real = report.output.os.replace

    def busy(src, dst):
        if Path(dst) == out:
            raise OSError(16, "Device or resource busy")
        real(src, dst)

    monkeypatch.setattr(report.output.os, "replace", busy)
    assert cli.main(["compare", "--methods", "spd-dmp", "--quick", "--no-plots",
                     "--out", str(out)]) == 1
    err = capsys.readouterr().err
    assert "could not be replaced (Device or resource busy)" in err and "Traceback" not in err
    (kept,) = [p for p in tmp_path.iterdir() if p.name.startswith("results.unpublished-")]
    assert (kept / report.MANIFEST).is_file()
    assert not out.exists()
    assert [p.name for p in tmp_path.iterdir()] == [kept.name]
