"""The ``lasa`` experiment: LASA handwriting skills as SPD profiles (manipulability
of a planar arm, variability stiffness), fitted on all demonstrations and
leave-one-out; the data from :mod:`evaluation.datasets.lasa`."""

from evaluation._lazy import lazy_attributes
from evaluation.registry import register_experiment

__all__ = ["lasa"]

_RUNNER = "evaluation.experiments.lasa.runner"
_CLI = "evaluation.experiments.lasa.cli"
_FIGURES = "evaluation.experiments.lasa.figures"
__getattr__, __dir__ = lazy_attributes(__name__, {"lasa": f"{_RUNNER}:lasa"})

register_experiment(
    "lasa", f"{_RUNNER}:lasa", add_arguments=f"{_CLI}:add_arguments",
    options=f"{_CLI}:options", default_methods=f"{_CLI}:default_methods",
    help="LASA handwriting skills (manipulability, stiffness): the four DMPs vs GMR "
    "4/7/10, leave-one-out (needs the extra lasa; not run by all)",
    figures=[("lasa_ellipses", f"{_FIGURES}:figure_lasa_ellipses", False),
             ("lasa_errors", f"{_FIGURES}:figure_lasa_errors", False)],
    examples=["spd-eval lasa --shapes Sshape --kind stiffness --quick --out lasa-sshape"],
)
