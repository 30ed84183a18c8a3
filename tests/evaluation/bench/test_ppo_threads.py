"""python -m evaluation.bench.ppo_threads: arguments checked before torch is imported."""

import importlib.util

import pytest

from evaluation.bench import ppo_threads


@pytest.mark.parametrize("argv", [["--steps", "0"], ["--repeat", "0"]])
def test_bad_arguments_are_usage_errors(argv, capsys):
    with pytest.raises(SystemExit) as exc:
        ppo_threads.main(argv)
    assert exc.value.code == 2
    assert "--steps and --repeat must be >= 1" in capsys.readouterr().err


@pytest.mark.integration
@pytest.mark.skipif(importlib.util.find_spec("stable_baselines3") is None,
                    reason="extra 'rl' not installed")
def test_prints_a_median_per_thread_setting(capsys):
    assert ppo_threads.main(["--steps", "64", "--repeat", "1"]) == 0
    out = capsys.readouterr().out
    assert "1 thread(s): median" in out and "load after" in out
