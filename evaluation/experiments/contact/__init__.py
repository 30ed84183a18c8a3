"""The ``contact`` experiment: learned stiffness profiles on the simulated Franka Panda
in contact, the surface slide (see docs/robot.md)."""

from evaluation._lazy import lazy_attributes
from evaluation.registry import register_experiment

__all__ = ["contact"]

_RUNNER = "evaluation.experiments.contact.runner"
__getattr__, __dir__ = lazy_attributes(__name__, {"contact": f"{_RUNNER}:contact"})

register_experiment(
    "contact", f"{_RUNNER}:contact", add_arguments=f"{_RUNNER}:add_arguments",
    options=f"{_RUNNER}:options", default_methods=f"{_RUNNER}:default_methods",
    help="learned stiffness on a simulated Franka Panda in contact (surface slide; needs "
    "the extra robot; not run by all)",
    figures=[("contact_forces", "evaluation.experiments.contact.figures:figure_contact_forces",
              False)],
    examples=["spd-eval contact --quick --out contact-quick"],
)
