"""The ``contact`` experiment: learned stiffness profiles on the simulated Franka Panda
in contact, the surface slide and the peg in hole (see docs/robot.md)."""

from evaluation.experiments.contact import figures
from evaluation.experiments.contact.runner import add_arguments, contact, default_methods, options
from evaluation.registry import register_experiment

__all__ = ["contact"]

register_experiment(
    "contact", contact, add_arguments=add_arguments, options=options,
    default_methods=default_methods,
    help="learned stiffness on a simulated Franka Panda in contact (surface slide, peg in "
    "hole; needs the extra robot; not run by all)",
    figures=[("contact_forces", figures.figure_contact_forces, False),
             ("contact_peg", figures.figure_peg_forces, False)],
)
