"""The ``generalize`` experiment: the demonstration sent to new goals and starts and
switched at mid-movement, with the paper's 20 I case."""

from evaluation._lazy import lazy_attributes
from evaluation.registry import register_experiment
from evaluation.settings import DMP_METHODS

__all__ = ["generalize"]

_RUNNER = "evaluation.experiments.generalize.runner"
_CLI = "evaluation.experiments.generalize.cli"
_FIGURES = "evaluation.experiments.generalize.figures"
__getattr__, __dir__ = lazy_attributes(__name__, {"generalize": f"{_RUNNER}:generalize"})

register_experiment(
    "generalize", f"{_RUNNER}:generalize", add_arguments=f"{_CLI}:add_arguments",
    options=f"{_CLI}:options", default_methods=DMP_METHODS,
    help="the four DMPs to 100 new goals, starts and mid-movement switches per seed, with "
    "the paper's 20 I case: non-SPD fraction, swelling, shape kept (not run by all)",
    figures=[("generalize_ellipses", f"{_FIGURES}:figure_generalize_ellipses", True),
             ("generalize_non_spd", f"{_FIGURES}:figure_generalize_non_spd", False)],
    examples=["spd-eval generalize --n-goals 10 --n-episodes 1 --quick --out generalize-quick"],
)
