"""The ``manipulability`` experiment: the Panda-LASA benchmark
(:mod:`evaluation.datasets.panda_lasa`) learned by every method and tracked with the
arm's redundancy (:mod:`spd_envs.robot.manipulability`); the runner and the figures."""

from evaluation._lazy import lazy_attributes
from evaluation.registry import register_experiment

__all__ = ["manipulability"]

_RUNNER = "evaluation.experiments.manipulability.runner"
_CLI = "evaluation.experiments.manipulability.cli"
_FIGURES = "evaluation.experiments.manipulability.figures"
__getattr__, __dir__ = lazy_attributes(__name__, {"manipulability": f"{_RUNNER}:manipulability"})

register_experiment(
    "manipulability", f"{_RUNNER}:manipulability", add_arguments=f"{_CLI}:add_arguments",
    options=f"{_CLI}:options", default_methods=f"{_CLI}:default_methods",
    help="Panda-LASA 3x3 manipulability: curvature beside R-LASA, every method held out "
    "and fitted, geometry-aware tracking vs Euclidean and posture-only, end to end (needs "
    "the extras lasa and robot; not run by all)",
    figures=[("manipulability_ellipses", f"{_FIGURES}:figure_manipulability_ellipses", False),
             ("manipulability_distances", f"{_FIGURES}:figure_manipulability_distances",
              False)],
    examples=["spd-eval manipulability --shapes Sshape --quick --out manipulability-quick"],
)
