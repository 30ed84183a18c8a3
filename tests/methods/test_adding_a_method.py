"""docs/adding-a-method.md is executable: its example is installed and run through spd-eval."""

import importlib.metadata
import re
import sys

import numpy as np
import pandas as pd
import pytest
from helpers import ROOT

import methods
from evaluation import cli
from methods import registry

pytestmark = pytest.mark.docs

PAGE = ROOT / "docs" / "adding-a-method.md"


def _blocks(language):
    return re.findall(rf"^```{language}\n(.*?)^```", PAGE.read_text(), re.S | re.M)


@pytest.fixture
def installed(isolated_registries, tmp_path, monkeypatch):
    """The page's module as the package my_package, declared by the page's entry point."""
    module = _blocks("python")[0]
    package = tmp_path / "my_package"
    package.mkdir()
    (package / "__init__.py").write_text("")
    (package / "geodesic.py").write_text(module)
    monkeypatch.syspath_prepend(str(tmp_path))
    monkeypatch.delitem(sys.modules, "my_package", raising=False)
    monkeypatch.delitem(sys.modules, "my_package.geodesic", raising=False)
    (toml,) = _blocks("toml")
    assert '[project.entry-points."spd_dmp.methods"]' in toml
    points = [importlib.metadata.EntryPoint(name=name, value=value,
                                            group=registry.ENTRY_POINT_GROUP)
              for name, value in re.findall(r'^(\S+)\s*=\s*"([^"]+)"', toml, re.M)]
    assert [p.name for p in points] == ["geodesic"]
    monkeypatch.setattr(registry, "_plugins_loaded", False)
    monkeypatch.setattr(registry.importlib.metadata, "entry_points", lambda group: points)
    monkeypatch.chdir(tmp_path)


def test_the_example_is_short_and_registers_itself():
    module = _blocks("python")[0]
    code = [line for line in module.splitlines() if line.strip()]
    assert len(code) <= 50, len(code)
    assert code[-1].startswith("methods.register(")


def test_the_page_runs(installed):
    """The usage block, with the page's module importable as my_package.geodesic."""
    for block in _blocks("python")[1:]:
        exec(compile(block, str(PAGE), "exec"), {})  # noqa: S102 - the page's own code
    assert "geodesic" in methods.available()


def test_it_appears_in_spd_eval(installed, tmp_path, capsys):
    assert cli.main(["--methods"]) == 0
    listing = capsys.readouterr().out
    shown = next(b for b in re.findall(r"^```console\n(.*?)^```", PAGE.read_text(), re.S | re.M))
    for line in listing.splitlines():
        assert line in shown, line  # the page shows what spd-eval prints
    out = tmp_path / "results"
    assert cli.main(["compare", "goal-switch", "--methods", "geodesic", "spd-dmp", "--quick",
                     "--no-plots", "--out", str(out)]) == 0
    summary = pd.read_csv(out / "compare_summary.csv").set_index("method")
    assert summary.loc["geodesic", "model"] == "Geodesic, minimum jerk"
    switch = pd.read_csv(out / "goal_switch.csv").set_index(["method", "setting"])
    mine = switch.loc[("geodesic", "episode")]
    assert mine["status"] == "ok" and mine["goal_reached"]
    # online (set_goal during the episode) and offline (reproduce) give the same profile
    assert mine["act_vs_reproduce_log_euclidean_max"] < 1e-10


def test_save_and_load_find_it(installed, tmp_path):
    from spd_envs.mass_spring_damper.demos import rotating_stiffness

    demo = rotating_stiffness(n_samples=50)
    policy = methods.make("geodesic", min_jerk=False).fit(demo)
    policy.save(tmp_path / "geodesic.npz")
    loaded = methods.load(tmp_path / "geodesic.npz")
    assert type(loaded).__name__ == "GeodesicPolicy" and loaded.min_jerk is False
    np.testing.assert_allclose(loaded.reproduce(), policy.reproduce())
