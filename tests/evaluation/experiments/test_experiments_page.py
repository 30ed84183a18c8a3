"""docs/experiments.md is executable: its experiment registers and runs through spd-eval."""

import re
from pathlib import Path

import pandas as pd

from evaluation import cli
from evaluation import registry as experiments_registry

PAGE = Path(__file__).resolve().parents[1] / "docs" / "experiments.md"


def test_the_page_lists_every_registered_experiment():
    text = PAGE.read_text()
    for name in experiments_registry.experiments():
        assert f"| `{name}`" in text, name
    assert "| `bench`" in text


def test_the_example_experiment_runs_in_spd_eval(monkeypatch, tmp_path, capsys):
    monkeypatch.setattr(experiments_registry, "_EXPERIMENTS",
                        dict(experiments_registry._EXPERIMENTS))
    (block,) = re.findall(r"^```python\n(.*?)^```", PAGE.read_text(), re.S | re.M)
    exec(compile(block, str(PAGE), "exec"), {})  # noqa: S102 - the page's own code
    assert "final-error" in cli.build_parser().format_help()
    assert "--scale" in cli.build_parser().format_help()
    out = tmp_path / "results"
    assert cli.main(["final-error", "--methods", "spd-dmp", "gmr-4", "--scale", "10",
                     "--quick", "--out", str(out)]) == 0
    table = pd.read_csv(out / "final_error.csv").set_index("method")
    assert table.loc["gmr-4", "final_error"] > table.loc["spd-dmp", "final_error"]
    assert "## final_error_summary" in capsys.readouterr().out
    assert cli.main(["final-error", "--scale", "-1", "--out", str(tmp_path / "r")]) == 2
    assert "--scale must be positive" in capsys.readouterr().err
    assert "final-error" not in cli._experiments(cli.build_parser(), [])  # not in all
