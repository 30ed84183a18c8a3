"""The ``manipulability`` experiment: the Panda-LASA benchmark
(:mod:`evaluation.datasets.panda_lasa`) learned by every method and tracked with the
arm's redundancy (:mod:`spd_envs.robot.manipulability`); the runner and the figures."""

from evaluation.experiments.manipulability import figures
from evaluation.experiments.manipulability.runner import (
    add_arguments,
    default_methods,
    manipulability,
    options,
)
from evaluation.registry import register_experiment

__all__ = ["manipulability"]

register_experiment(
    "manipulability", manipulability, add_arguments=add_arguments, options=options,
    default_methods=default_methods,
    help="Panda-LASA 3x3 manipulability: curvature beside R-LASA, every method held out "
    "and fitted, geometry-aware tracking vs Euclidean and posture-only, end to end (needs "
    "the extras lasa and robot; not run by all)",
    figures=[("manipulability_ellipses", figures.figure_manipulability_ellipses, False),
             ("manipulability_distances", figures.figure_manipulability_distances, False)],
)
