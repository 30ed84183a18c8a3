"""The paper's three experiments (Section IV): ``reproduce``, ``goal-switch`` and
``compare``, their runners (:mod:`~evaluation.experiments.paper.runner`) and
Figs. 1-5 (:mod:`~evaluation.experiments.paper.figures`)."""

from evaluation._lazy import lazy_attributes
from evaluation.registry import register_experiment
from evaluation.settings import DMP_METHODS

__all__ = ["compare", "goal_switch", "reproduce"]

_RUNNER = "evaluation.experiments.paper.runner"
_CLI = "evaluation.experiments.paper.cli"
_FIGURES = "evaluation.experiments.paper.figures"
__getattr__, __dir__ = lazy_attributes(__name__, {
    **{name: f"{_RUNNER}:{name}" for name in ("compare", "goal_switch", "reproduce")},
    "method_names": f"{_CLI}:method_names",
})

register_experiment(
    "reproduce", f"{_RUNNER}:reproduce", in_all=True, default_methods=DMP_METHODS,
    help="the four DMPs learn and reproduce the paper's stiffness demonstration "
    "(Figs. 1, 2)",
    figures=[("fig1_reproduce_ellipses", f"{_FIGURES}:figure_reproduce_ellipses", True),
             ("fig2_reproduce_distances", f"{_FIGURES}:figure_reproduce_distances", False)],
    examples=["spd-eval reproduce --quick --out reproduce-quick"],
)
register_experiment(
    "goal-switch", f"{_RUNNER}:goal_switch", in_all=True, default_methods=DMP_METHODS,
    help="switch the goal by 90 degrees at the middle of the movement (Figs. 3, 4)",
    figures=[("fig3_goal_switch_ellipses", f"{_FIGURES}:figure_goal_switch_ellipses", True),
             ("fig4_goal_switch_distances", f"{_FIGURES}:figure_goal_switch_distances",
              False)],
    examples=["spd-eval goal-switch --methods spd-dmp euclidean-dmp --seeds 0 1 "
              "--out goal-switch-results"],
)
register_experiment(
    "compare", f"{_RUNNER}:compare", in_all=True, default_methods=f"{_CLI}:method_names",
    help="SPD-DMP vs GMM/GMR with 1, 4, 7, 10 states and the baseline DMPs, Table I "
    "(Fig. 5)",
    figures=[("fig5_compare_errors", f"{_FIGURES}:figure_compare_errors", False)],
    examples=["spd-eval compare --methods spd-dmp gmr-4 --quick --out compare-quick"],
)
