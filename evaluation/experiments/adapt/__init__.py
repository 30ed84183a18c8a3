"""The ``adapt`` experiment: policy search adapts the imitated SPD-DMP to a
disturbance the demonstration did not see (see docs/learning.md)."""

from evaluation.experiments.adapt import figures
from evaluation.experiments.adapt.runner import adapt, add_arguments, options
from evaluation.registry import register_experiment

__all__ = ["adapt"]

register_experiment(
    "adapt", adapt, add_arguments=add_arguments, options=options,
    default_methods=("spd-dmp",),
    help="policy search adapts the imitated SPD-DMP to a stronger disturbance along x, vs "
    "the best constant and a force-aligned stiffness (not run by all)",
    figures=[("adapt_learning_curves", figures.figure_adapt_learning_curves, False),
             ("adapt_ellipses", figures.figure_adapt_ellipses, True)],
)
