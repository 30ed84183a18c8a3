"""The before/after command, the floor's compiled loops and the asv suite."""

import os
import shutil
import sys
import time

import pytest

from evaluation.bench import against, floor

pytestmark = pytest.mark.integration


def test_against_prints_one_row_per_case_with_its_target(capsys):
    # this tree against itself: both columns time the same code
    case = "spd-dmp fit, demo"
    assert against.main([str(against.HERE), "--rounds", "1", "--repeat", "2",
                         "--case", f"^{case}$"]) == 0
    rows = [line for line in capsys.readouterr().out.splitlines() if line.startswith(f"| {case}")]
    assert len(rows) == 1
    cells = [c.strip() for c in rows[0].strip("|").split("|")]
    old_ms, new_ms, ratio = float(cells[1]), float(cells[2]), float(cells[3])
    assert old_ms > 0 and new_ms > 0 and ratio == pytest.approx(old_ms / new_ms, rel=0.01)
    assert cells[5] == ">= 2"


def test_against_lists_every_group_and_refuses_bad_input(capsys, tmp_path):
    assert against.main(["--list", "--group", "targets", "--group", "env"]) == 0
    listed = capsys.readouterr().out.splitlines()
    assert "spd-dmp 1000 goals batched" in listed and "env raw 2-DoF episode" in listed
    assert len(against._cases()["methods"]) == 2 * len(against._study().default_methods(
        against._study().BenchConfig()))
    with pytest.raises(SystemExit):
        against.main([str(tmp_path)])
    assert "must be a source tree holding evaluation/" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        against.main([str(against.HERE), "--case", "no such case"])
    assert "no case of" in capsys.readouterr().err


def test_the_kernel_flag_reaches_the_workers(tmp_path):
    assert against.build_parser().parse_args([str(tmp_path), "--kernel", "python"]).kernel == \
        "python"
    assert against._worker_env(tmp_path, "python")["SPD_DMP_KERNEL"] == "python"
    assert against._worker_env(tmp_path)["PYTHONPATH"].split(os.pathsep)[0] == str(tmp_path)


@pytest.mark.skipif(shutil.which("cc") is None and shutil.which("gcc") is None,
                    reason="no C compiler")
def test_the_compiled_loops_do_the_packages_arithmetic(tmp_path):
    dll = floor.compile_kernels(tmp_path)
    dmp = floor.dmp_floor(repeat=2)
    assert dmp["rel_diff"] < 1e-12
    assert {"reproduce", "reproduce compiled", "python loop", "compiled loop"} < dmp.keys()
    env = floor.vector_env_floor(dll, num_envs=4, steps=5, repeat=2)
    assert env["rel_diff"] < 1e-12 and env["compiled step"] > 0.0


def test_asv_benchmarks_run_on_cpu_time():
    sys.path.insert(0, str(against.HERE / "evaluation" / "bench" / "asv"))
    try:
        from benchmarks import bench_env, bench_methods
    finally:
        sys.path.pop(0)
    assert bench_methods.PaperDemo.timer is time.process_time
    assert bench_env.VectorEnvStep.timer is time.process_time
    batch = bench_methods.BatchGoals()
    for b in bench_methods.BatchGoals.params[0][:2]:  # one (m, m) goal and a batch of one
        batch.setup(b)
        batch.time_reproduce(b)
    assert batch.goals.shape == (1, 2, 2)
    kernels = bench_methods.SPDDMPKernels()
    for kernel in bench_methods.SPDDMPKernels.params[0]:
        kernels.setup(kernel, "demo")
        kernels.time_reproduce(kernel, "demo")
    memory = bench_methods.Memory()
    memory.setup("spd-dmp batch")
    assert callable(memory.call)
