"""The ``generalize`` experiment: the demonstration sent to new goals and starts and
switched at mid-movement, with the paper's 20 I case."""

from evaluation.experiments.generalize import figures
from evaluation.experiments.generalize.runner import (
    DEFAULT_METHODS,
    add_arguments,
    generalize,
    options,
)
from evaluation.registry import register_experiment

__all__ = ["generalize"]

register_experiment(
    "generalize", generalize, add_arguments=add_arguments, options=options,
    default_methods=DEFAULT_METHODS,
    help="the four DMPs to 100 new goals, starts and mid-movement switches per seed, with "
    "the paper's 20 I case: non-SPD fraction, swelling, shape kept (not run by all)",
    figures=[("generalize_ellipses", figures.figure_generalize_ellipses, True),
             ("generalize_non_spd", figures.figure_generalize_non_spd, False)],
)
