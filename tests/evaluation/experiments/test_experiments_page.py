"""docs/experiments.md is executable: its experiment registers and runs through spd-eval."""

import re

import pandas as pd
import pytest
from helpers import ROOT

from evaluation import cli
from evaluation import registry as experiments_registry
from evaluation.settings import Settings
from methods import registry as methods_registry

pytestmark = pytest.mark.docs

PAGE = ROOT / "docs" / "experiments.md"


def table_rows(text: str) -> dict[str, list[str]]:
    """The rows of the page's table of experiments: name -> cells after the name."""
    rows = {}
    for line in text.splitlines():
        match = re.match(r"\| `([\w-]+)`[^|]*\|(.*)\|\s*$", line)
        if match:
            rows[match[1]] = [cell.strip() for cell in match[2].split("|")]
    return rows


def row_problems(text: str, settings: Settings | None = None) -> list[str]:
    """Where the table disagrees with the registry: a missing row, other default
    methods or other figures than the experiment registered."""
    settings = settings or Settings.default()
    rows, problems = table_rows(text), []
    for name, entry in experiments_registry.experiments().items():
        if name not in rows:
            problems.append(f"{name}: no row")
            continue
        default_cell, figures_cell = rows[name][0], rows[name][-1]
        specs = entry.methods_for(settings)
        listed = re.match(r"`([^`]*)`", default_cell)
        if default_cell.startswith("every registered method"):
            registered = methods_registry.available()
            if [methods_registry.parse_spec(s)[0] for s in specs] != registered:
                problems.append(f"{name}: defaults {specs} are not every registered method")
        elif listed is None or listed[1].split() != specs:
            problems.append(f"{name}: the page says {default_cell!r}, the registry {specs}")
        stems = [stem for stem, _, _ in entry.figures]
        if re.findall(r"`([\w-]+)`", figures_cell) != stems:
            problems.append(f"{name}: the page says figures {figures_cell!r}, the registry {stems}")
    return problems


def test_the_table_matches_the_registry():
    text = PAGE.read_text()
    assert row_problems(text) == []
    assert "bench" in table_rows(text)


def test_the_table_check_sees_a_missing_or_stale_row():
    text = PAGE.read_text()
    stale = text.replace("`fig5_compare_errors`", "`fig5`")
    assert row_problems(stale) == ["compare: the page says figures '`fig5`', the registry "
                                   "['fig5_compare_errors']"]
    without = "\n".join(line for line in text.splitlines() if not line.startswith("| `adapt`"))
    assert row_problems(without) == ["adapt: no row"]


@pytest.mark.integration
def test_the_example_experiment_runs_in_spd_eval(isolated_registries, tmp_path, capsys):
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
