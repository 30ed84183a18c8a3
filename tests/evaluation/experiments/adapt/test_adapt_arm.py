"""spd-eval adapt --env panda-slide: policy search on the arm, its budget, its numbers."""

import numpy as np
import pytest

pytest.importorskip("mujoco")

from evaluation import registry  # noqa: E402
from evaluation.experiments.adapt.arm import ArmSettings  # noqa: E402
from evaluation.experiments.adapt.runner import adapt, options  # noqa: E402
from evaluation.settings import Settings  # noqa: E402

pytestmark = pytest.mark.integration

TINY = ArmSettings(iterations=1, population=2, train_episodes=1, eval_episodes=2)


@pytest.fixture(scope="module")
def result():
    return adapt(Settings.default(), seeds=(0,), learners=["pibb"], env="panda-slide",
                 arm_settings=TINY)


def test_rows_budget_and_the_changed_condition_defeats_imitation(result):
    rows = result.tables["adapt"].set_index("method")
    assert set(rows.index) == {"imitated", "imitated (friction 0.3)", "task-aligned", "pibb"}
    assert rows.loc["pibb", "env_steps"] == TINY.env_steps == 1 * 3 * 1 * 75
    assert rows["success_rate"].between(0.0, 1.0).all() and np.isfinite(rows["return"]).all()
    # the held-out episodes the imitated profile passes at friction 0.3, it fails at 0.6
    assert rows.loc["imitated (friction 0.3)", "success_rate"] == 1.0
    assert rows.loc["imitated", "success_rate"] < 1.0
    assert rows.loc["task-aligned", "success_rate"] == 1.0
    summary = result.summary["adapt_summary"]
    assert list(summary["method"]) == ["imitated (friction 0.3)", "imitated", "pibb",
                                       "task-aligned"]
    assert "225 environment steps" in result.notes["adapt_summary"]
    profiles = result.tables["adapt_profiles"]
    assert set(profiles["method"]) == {"imitated", "task-aligned", "pibb"}


def test_figures_are_drawn(result, tmp_path):
    import matplotlib

    matplotlib.use("Agg")
    from evaluation.plots import write_figures

    files = write_figures("adapt", result.tables, tmp_path)
    assert [p.name for p in files] == ["adapt_learning_curves.png", "adapt_ellipses.png"]


def test_options_and_bad_input():
    import argparse

    parser = argparse.ArgumentParser()
    registry.experiment("adapt").add_arguments(parser)
    parser.add_argument("--quick", action="store_true")
    args = parser.parse_args(["--env", "panda-slide", "--quick"])
    assert options(args)["env"] == "panda-slide" and options(args)["iterations"] is None
    with pytest.raises(ValueError, match="env must be one of"):
        adapt(env="panda", arm_settings=TINY)
    with pytest.raises(ValueError, match="ppo"):
        adapt(env="panda-slide", learners=["ppo"], arm_settings=TINY)
