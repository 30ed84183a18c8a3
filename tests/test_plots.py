import sys

import numpy as np
import pytest

from evaluation import plots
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
    with pytest.raises(MissingExtraError, match=r"spd-dmp\[plot\]"):
        plots.write_figures("compare", {}, tmp_path)
    assert list(tmp_path.iterdir()) == []


def test_registered_figures_are_written(monkeypatch, tmp_path):
    from matplotlib.figure import Figure

    monkeypatch.setattr(plots, "FIGURES", dict(plots.FIGURES))
    plots.register_figures("study", [("study_fig", lambda tables: Figure(), False)])
    with pytest.raises(ValueError, match="already registered"):
        plots.register_figures("study", [])
    with pytest.raises(ValueError, match="tuples"):
        plots.register_figures("other", [("stem", "not callable", False)])
    assert [p.name for p in plots.write_figures("study", {}, tmp_path)] == ["study_fig.png"]
    assert plots.write_figures("no-figures", {}, tmp_path) == []
