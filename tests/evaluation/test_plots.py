import sys

import numpy as np
import pytest

from evaluation import plots, registry
from evaluation.experiments.paper import figures as paper_figures
from evaluation.parallel import MissingExtraError

pytest.importorskip("matplotlib")


def test_ellipse_axes_follow_the_eigenvectors():
    from matplotlib.figure import Figure

    ax = Figure().subplots()
    horizontal = np.diag([400.0, 100.0])
    c, s = np.cos(np.pi / 6), np.sin(np.pi / 6)
    r = np.array([[c, -s], [s, c]])
    rotated = r @ horizontal @ r.T  # major axis at 30 degrees
    plots.draw_ellipses(ax, np.zeros((2, 2)), np.stack([horizontal, rotated]), 0.01,
                        label="x")
    first, second = ax.patches
    assert first.width == pytest.approx(8.0) and first.height == pytest.approx(2.0)
    assert first.angle % 180 == pytest.approx(0.0, abs=1e-9)
    assert second.angle % 180 == pytest.approx(30.0)
    # one legend entry for the whole set
    assert [p.get_label() for p in ax.patches] == ["x", None]


def test_missing_matplotlib_says_what_to_install(monkeypatch, tmp_path):
    monkeypatch.setitem(sys.modules, "matplotlib", None)
    monkeypatch.setitem(sys.modules, "matplotlib.figure", None)
    with pytest.raises(MissingExtraError, match=r'pip install "matplotlib>=3\.7" \(extra "plot"\)'):
        plots.write_figures("compare", {}, tmp_path)
    assert list(tmp_path.iterdir()) == []


def test_registered_figures_are_written(isolated_registries, tmp_path):
    from matplotlib.figure import Figure

    study = [("study_fig", lambda tables: Figure(), False)]
    registry.register_experiment("study", lambda *a, **k: None, help="x", figures=study)
    with pytest.raises(ValueError, match="tuples"):
        registry.register_experiment("other", lambda *a, **k: None, help="x",
                                     figures=[("stem", "not callable", False)])
    assert [p.name for p in plots.write_figures("study", {}, tmp_path)] == ["study_fig.png"]
    registry.register_experiment("no-figures", lambda *a, **k: None, help="x")
    assert plots.write_figures("no-figures", {}, tmp_path) == []


def test_coinciding_curves_take_turns_along_one_path():
    base = np.geomspace(1e-4, 1e-7, 50)
    curves = [base, 1.1 * base, 100.0 * base, base.copy(), np.r_[base[:-1], np.nan]]
    assert plots.coinciding(curves) == [(0, 4), (1, 4), (0, 1), (2, 4), (3, 4)]
    assert plots.shared_dashes(0, 1) == "-"
    # n curves: equal dashes, each shifted by one dash, so together they draw the whole path
    offsets = [plots.shared_dashes(k, 4)[0] for k in range(4)]
    on, off = plots.shared_dashes(0, 4)[1]
    assert np.allclose(np.diff(offsets), on) and off == 3 * on


def test_compare_figure_with_the_four_dmps_draws_each_method():
    import pandas as pd

    t = 0.01 * np.arange(40)
    methods = ["gmr-4", "spd-dmp", "euclidean-dmp", "cholesky-dmp", "log-euclidean-dmp"]
    errors = {"gmr-4": 1e-2, "spd-dmp": 1e-6, "euclidean-dmp": 1.2e-6,
              "cholesky-dmp": 1.1e-6, "log-euclidean-dmp": 1e-6}
    per_time = pd.concat([
        pd.DataFrame({"method": m, "seed": 0, "time": t,
                      "log_euclidean_distance": np.r_[0.0, np.full(39, errors[m])]})
        for m in methods], ignore_index=True)
    fig = paper_figures.figure_compare_errors({"compare_per_time": per_time})
    lines = fig.axes[0].get_lines()
    assert [line.get_label() for line in lines] == [
        "GMM/GMR, 4 states", "SPD-DMP", "Euclidean DMP", "Cholesky DMP", "Log-Euclidean DMP"]
    assert lines[0].get_linestyle() == "-"  # alone
    assert all(line.get_linestyle() != "-" for line in lines[1:])  # coinciding: dashed
    assert np.isnan(lines[1].get_ydata()[0])  # the exact zero is not drawn at 1e-16
