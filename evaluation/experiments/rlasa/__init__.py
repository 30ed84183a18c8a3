"""The ``rlasa`` experiment: the R-LASA SPD benchmark, its dataset adapter
(:mod:`~evaluation.experiments.rlasa.dataset`), the published protocols
(:mod:`~evaluation.experiments.rlasa.protocols`), the runner and the figures."""

from evaluation.experiments.rlasa import figures
from evaluation.experiments.rlasa.runner import add_arguments, default_methods, options, rlasa
from evaluation.registry import register_experiment

__all__ = ["rlasa"]

register_experiment(
    "rlasa", rlasa, add_arguments=add_arguments, options=options,
    default_methods=default_methods,
    help="R-LASA SPD benchmark: RiemannianFlow's, SDS-RM's and the held-out protocol, "
    "published errors beside ours (needs the extra lasa; not run by all)",
    figures=[("rlasa_summary", figures.figure_rlasa_summary, False),
             ("rlasa_shapes", figures.figure_rlasa_shapes, False)],
)
