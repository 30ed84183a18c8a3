"""Adding an experiment is one folder, one test and one row of docs/experiments.md.

The folder below is what ``evaluation/experiments/<name>/`` would hold (its
``__init__.py`` registers the experiment, with its figures and default methods);
importing it, as ``evaluation/experiments/__init__.py`` imports every folder or
as the entry-point group ``spd_dmp.experiments`` does for another package, is
all ``spd-eval`` needs: the command line, the ``--methods`` help, the figures
and the check of the docs table follow from the registry.
"""

import importlib
import importlib.metadata
import sys
from textwrap import dedent

import pandas as pd
import pytest
from helpers import ROOT
from test_experiments_page import row_problems

from evaluation import cli
from evaluation import registry as experiments_registry

pytestmark = pytest.mark.integration

FOLDER = {
    "__init__.py": '''
        """The final-spread experiment: how far apart the seeds' last samples are."""
        from evaluation.registry import register_experiment

        from final_spread.figures import figure_spread
        from final_spread.runner import DEFAULT_METHODS, final_spread

        register_experiment(
            "final-spread", final_spread, help="spread of the last sample over seeds",
            default_methods=DEFAULT_METHODS, figures=[("final_spread", figure_spread, False)],
        )
    ''',
    "runner.py": '''
        import pandas as pd

        from evaluation import harness
        from evaluation.registry import ExperimentResult
        from evaluation.settings import DEFAULT_SEEDS, Settings

        DEFAULT_METHODS = ("spd-dmp", "gmr-4")


        def final_spread(settings=None, *, methods=None, seeds=DEFAULT_SEEDS, **ignored):
            settings = settings or Settings.default()
            rows = []
            for spec in harness.check_methods(methods, DEFAULT_METHODS):
                for seed in seeds:
                    demo = harness.demonstration(settings, seed)
                    last = harness.make_policy(spec, settings).fit(demo).reproduce()[-1]
                    rows.append({"method": spec, "seed": seed, "x00": last[0, 0]})
            table = pd.DataFrame(rows)
            return ExperimentResult("final-spread", tables={"final_spread": table})
    ''',
    "figures.py": '''
        def figure_spread(tables):
            from matplotlib.figure import Figure

            fig = Figure()
            fig.subplots().plot(tables["final_spread"]["x00"], "o")
            return fig
    ''',
}


@pytest.fixture
def folder(tmp_path, monkeypatch, isolated_registries):
    """The experiment's folder, written as a package on the path."""
    package = tmp_path / "final_spread"
    package.mkdir()
    for name, text in FOLDER.items():
        (package / name).write_text(dedent(text))
    monkeypatch.syspath_prepend(str(tmp_path))
    yield package
    for name in [m for m in sys.modules if m.split(".")[0] == "final_spread"]:
        del sys.modules[name]


def test_one_folder_registers_a_working_experiment(folder, tmp_path, capsys):
    importlib.import_module("final_spread")
    help_text = cli.build_parser().format_help()
    assert "final-spread" in help_text and "spread of the last sample" in help_text
    assert "final-spread: spd-dmp gmr-4" in cli.default_methods_text()
    out = tmp_path / "results"
    assert cli.main(["final-spread", "--quick", "--seeds", "0", "1", "--out", str(out)]) == 0
    table = pd.read_csv(out / "final_spread.csv")
    assert list(dict.fromkeys(table["method"])) == ["spd-dmp", "gmr-4"]
    if importlib.util.find_spec("matplotlib") is not None:
        assert (out / "final_spread.png").exists()
    # the docs table is checked against the registry: its one missing row is named
    page = (ROOT / "docs" / "experiments.md").read_text()
    assert row_problems(page) == ["final-spread: no row"]
    row = "| `final-spread` | `spd-dmp gmr-4` | spread | `final_spread` | `final_spread` |"
    assert row_problems(page.replace("| `bench`", row + "\n| `bench`")) == []


def test_another_package_adds_it_through_the_entry_point_group(folder, monkeypatch):
    point = importlib.metadata.EntryPoint(name="final-spread", value="final_spread",
                                          group=experiments_registry.ENTRY_POINT_GROUP)
    monkeypatch.setattr(experiments_registry, "_plugins_loaded", False)
    monkeypatch.setattr(experiments_registry.importlib.metadata, "entry_points",
                        lambda group: [point] if group == point.group else [])
    assert "final-spread" in experiments_registry.experiments()
    assert experiments_registry.experiment("final-spread").methods_for(None) == [
        "spd-dmp", "gmr-4"]


def test_an_entry_point_that_registers_nothing_warns(folder, monkeypatch, tmp_path):
    (tmp_path / "empty_plugin.py").write_text("")
    point = importlib.metadata.EntryPoint(name="ghost", value="empty_plugin",
                                          group=experiments_registry.ENTRY_POINT_GROUP)
    monkeypatch.setattr(experiments_registry, "_plugins_loaded", False)
    monkeypatch.setattr(experiments_registry.importlib.metadata, "entry_points",
                        lambda group: [point])
    with pytest.warns(experiments_registry.PluginWarning, match="registered no experiment"):
        known = experiments_registry.experiments()
    assert "ghost" not in known and "reproduce" in known
    sys.modules.pop("empty_plugin", None)
