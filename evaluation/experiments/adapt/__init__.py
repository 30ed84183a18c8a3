"""The ``adapt`` experiment: policy search adapts the imitated SPD-DMP to a
disturbance the demonstration did not see (see docs/learning.md)."""

from evaluation._lazy import lazy_attributes
from evaluation.registry import register_experiment

__all__ = ["adapt"]

_RUNNER = "evaluation.experiments.adapt.runner"
_FIGURES = "evaluation.experiments.adapt.figures"
__getattr__, __dir__ = lazy_attributes(__name__, {"adapt": f"{_RUNNER}:adapt"})

register_experiment(
    "adapt", f"{_RUNNER}:adapt", add_arguments=f"{_RUNNER}:add_arguments",
    options=f"{_RUNNER}:options", default_methods=("spd-dmp",),
    help="policy search adapts the imitated SPD-DMP to a stronger disturbance along x, vs "
    "the best constant and a force-aligned stiffness (not run by all)",
    figures=[("adapt_learning_curves", f"{_FIGURES}:figure_adapt_learning_curves", False),
             ("adapt_ellipses", f"{_FIGURES}:figure_adapt_ellipses", True)],
    examples=["spd-eval adapt --learners pibb --quick --out adapt-quick",
              "spd-eval adapt --learners pibb --iterations 20 --seeds 0 --out adapt-20",
              "spd-eval adapt --learners pibb ppo --torch-threads 1 --out adapt-ppo"],
)
