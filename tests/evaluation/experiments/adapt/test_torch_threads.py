"""``spd-eval adapt --torch-threads``: torch's intra-op threads while each PPO trial runs."""

import sys
import types

import numpy as np
import pytest

from evaluation import cli
from evaluation.experiments.adapt import runner
from evaluation.settings import Settings


class _Threads:
    """A stand-in of torch's thread setting, recording what a PPO trial saw."""

    def __init__(self, threads):
        self.threads = threads
        self.calls = []

    def get_num_threads(self):
        return self.threads

    def set_num_threads(self, n):
        self.calls.append(n)
        self.threads = n


def _trial(monkeypatch, torch, **kwargs):
    seen = {}

    def ppo(ss, **ignored):
        seen["threads"] = torch.threads
        return {"rows": [{"method": "ppo"}], "curves": [], "profiles": []}

    monkeypatch.setattr(runner, "_ppo", ppo)
    out = runner._ppo_trial(np.random.SeedSequence(0), settings=Settings.quick(),
                            adapt_settings=runner.AdaptSettings.quick(), seed=0,
                            env_steps=10, **kwargs)
    return seen["threads"], out


def test_a_ppo_trial_runs_with_the_threads_asked_and_restores_torch(monkeypatch):
    torch = _Threads(threads=8)
    monkeypatch.setitem(sys.modules, "torch", types.SimpleNamespace(
        get_num_threads=torch.get_num_threads, set_num_threads=torch.set_num_threads))
    during, out = _trial(monkeypatch, torch)  # the default: one thread
    assert during == 1 and torch.threads == 8
    assert out["rows"][0]["torch_threads"] == 1
    during, out = _trial(monkeypatch, torch, torch_threads=3)
    assert during == 3 and torch.threads == 8 and out["rows"][0]["torch_threads"] == 3


def test_the_real_torch_setting_is_restored(monkeypatch):
    torch = pytest.importorskip("torch")
    before = torch.get_num_threads()
    seen = {}

    def ppo(ss, **ignored):
        seen["threads"] = torch.get_num_threads()
        return {"rows": [{"method": "ppo"}], "curves": [], "profiles": []}

    monkeypatch.setattr(runner, "_ppo", ppo)
    runner._ppo_trial(np.random.SeedSequence(0), settings=Settings.quick(),
                      adapt_settings=runner.AdaptSettings.quick(), seed=0, env_steps=10,
                      torch_threads=1)
    assert seen["threads"] == 1 and torch.get_num_threads() == before


@pytest.mark.parametrize("bad", [0, -2, 1.5, True, "2"])
def test_bad_torch_threads_are_refused_before_any_work(bad):
    with pytest.raises(ValueError, match="torch_threads must be an integer >= 1"):
        runner.adapt(Settings.quick(), seeds=(0,), learners=["pibb"], torch_threads=bad)


def test_the_option_and_its_default_reach_the_experiment(tmp_path, capsys):
    args = cli.build_parser(["adapt"]).parse_args(["adapt"])
    assert runner.options(args)["torch_threads"] == 1
    args = cli.build_parser(["adapt"]).parse_args(["adapt", "--torch-threads", "2"])
    assert runner.options(args)["torch_threads"] == 2
    assert cli.main(["adapt", "--torch-threads", "0", "--out", str(tmp_path / "r")]) == 2
    assert "--torch-threads must be >= 1; found 0" in capsys.readouterr().err
