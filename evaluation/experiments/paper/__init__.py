"""The paper's three experiments (Section IV): ``reproduce``, ``goal-switch`` and
``compare``, their runners (:mod:`~evaluation.experiments.paper.runner`) and
Figs. 1-5 (:mod:`~evaluation.experiments.paper.figures`)."""

from evaluation.experiments.paper import figures
from evaluation.experiments.paper.runner import compare, goal_switch, method_names, reproduce
from evaluation.registry import register_experiment
from evaluation.settings import DMP_METHODS

__all__ = ["compare", "goal_switch", "reproduce"]

register_experiment(
    "reproduce", reproduce, in_all=True, default_methods=DMP_METHODS,
    help="the four DMPs learn and reproduce the paper's stiffness demonstration "
    "(Figs. 1, 2)",
    figures=[("fig1_reproduce_ellipses", figures.figure_reproduce_ellipses, True),
             ("fig2_reproduce_distances", figures.figure_reproduce_distances, False)],
)
register_experiment(
    "goal-switch", goal_switch, in_all=True, default_methods=DMP_METHODS,
    help="switch the goal by 90 degrees at the middle of the movement (Figs. 3, 4)",
    figures=[("fig3_goal_switch_ellipses", figures.figure_goal_switch_ellipses, True),
             ("fig4_goal_switch_distances", figures.figure_goal_switch_distances, False)],
)
register_experiment(
    "compare", compare, in_all=True, default_methods=method_names,
    help="SPD-DMP vs GMM/GMR with 1, 4, 7, 10 states and the baseline DMPs, Table I "
    "(Fig. 5)",
    figures=[("fig5_compare_errors", figures.figure_compare_errors, False)],
)
