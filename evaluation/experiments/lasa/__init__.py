"""The ``lasa`` experiment: LASA handwriting skills as SPD profiles (manipulability
of a planar arm, variability stiffness), fitted on all demonstrations and
leave-one-out; the data from :mod:`evaluation.datasets.lasa`."""

from evaluation.experiments.lasa import figures
from evaluation.experiments.lasa.runner import add_arguments, default_methods, lasa, options
from evaluation.registry import register_experiment

__all__ = ["lasa"]

register_experiment(
    "lasa", lasa, add_arguments=add_arguments, options=options,
    default_methods=default_methods,
    help="LASA handwriting skills (manipulability, stiffness): the four DMPs vs GMR "
    "4/7/10, leave-one-out (needs the extra lasa; not run by all)",
    figures=[("lasa_ellipses", figures.figure_lasa_ellipses, False),
             ("lasa_errors", figures.figure_lasa_errors, False)],
)
