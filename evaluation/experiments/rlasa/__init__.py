"""The ``rlasa`` experiment: the R-LASA SPD benchmark, its dataset adapter
(:mod:`~evaluation.experiments.rlasa.dataset`), the published protocols
(:mod:`~evaluation.experiments.rlasa.protocols`), the runner, its command line
(:mod:`~evaluation.experiments.rlasa.cli`) and the figures."""

from evaluation._lazy import lazy_attributes
from evaluation.registry import register_experiment

__all__ = ["rlasa"]

_RUNNER = "evaluation.experiments.rlasa.runner"
_CLI = "evaluation.experiments.rlasa.cli"
_FIGURES = "evaluation.experiments.rlasa.figures"
__getattr__, __dir__ = lazy_attributes(__name__, {"rlasa": f"{_RUNNER}:rlasa"})

register_experiment(
    "rlasa", f"{_RUNNER}:rlasa", add_arguments=f"{_CLI}:add_arguments",
    options=f"{_CLI}:options", default_methods=f"{_CLI}:default_methods",
    help="R-LASA SPD benchmark: RiemannianFlow's, SDS-RM's and the held-out protocol, "
    "published errors beside ours (needs the extra lasa; not run by all)",
    figures=[("rlasa_summary", f"{_FIGURES}:figure_rlasa_summary", False),
             ("rlasa_shapes", f"{_FIGURES}:figure_rlasa_shapes", False)],
    examples=["spd-eval rlasa --shapes Sshape heee --protocol held-out --n-jobs 2 "
              "--out rlasa-two-shapes"],
)
