"""The ``contact`` experiment: learned stiffness profiles on the simulated Franka Panda
in contact, the surface slide and the peg in hole (see docs/robot.md)."""

from evaluation._lazy import lazy_attributes
from evaluation.registry import register_experiment

__all__ = ["contact"]

_RUNNER = "evaluation.experiments.contact.runner"
_CLI = "evaluation.experiments.contact.cli"
__getattr__, __dir__ = lazy_attributes(__name__, {"contact": f"{_RUNNER}:contact"})

register_experiment(
    "contact", f"{_RUNNER}:contact", add_arguments=f"{_CLI}:add_arguments",
    options=f"{_CLI}:options", default_methods=f"{_CLI}:default_methods",
    help="learned stiffness on a simulated Franka Panda in contact (surface slide, peg in "
    "hole; needs the extra robot; not run by all)",
    figures=[("contact_forces", "evaluation.experiments.contact.figures:figure_contact_forces",
              False),
             ("contact_peg", "evaluation.experiments.contact.figures:figure_peg_forces", False)],
    examples=["spd-eval contact --quick --out contact-quick"],
)
