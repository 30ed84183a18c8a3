"""The command line of ``spd-eval rlasa``: its options and default methods.

Kept apart from the runner so that ``spd-eval rlasa --help`` imports neither the
experiment nor the dataset (only the method registry, for the default methods).
"""

from __future__ import annotations

import argparse
from typing import Any

from evaluation.settings import Settings
from methods import registry

__all__ = ["PROTOCOLS", "QUICK_SHAPES", "add_arguments", "default_methods", "options"]

#: Protocol names, in table order.
PROTOCOLS: tuple[str, ...] = ("riemannianflow", "sdsrm", "held-out")
#: Shapes of ``quick=True``: a smooth S, loops, and several patterns from several starts.
QUICK_SHAPES: tuple[str, ...] = ("Sshape", "heee", "Multi_Models_1")


def default_methods(settings: Settings | None = None) -> list[str]:
    """Every registered method, as a spec: a family's default made explicit (``gmr-10``).

    ``settings`` is not used: the method's own defaults give the spec (the bare
    name where the factory's parameters do not show the family's parameter).
    """
    specs = []
    for name in registry.available():
        param = registry.entry(name).spec_param
        value = None if param is None else registry.make(name).get_params().get(param)
        specs.append(name if value is None else f"{name}-{value}")
    return specs


def add_arguments(group: Any) -> None:
    """``--shapes`` and ``--protocol`` of ``spd-eval rlasa``."""
    try:
        group.add_argument("--shapes", nargs="+", metavar="SHAPE",
                           help="R-LASA shapes (default: all 30; with --quick: "
                           + " ".join(QUICK_SHAPES) + ")")
    except argparse.ArgumentError:
        pass  # lasa defines --shapes too, over the same 30 LASA names: one option serves both
    group.add_argument("--protocol", nargs="+", choices=PROTOCOLS, metavar="PROTOCOL",
                       help="riemannianflow, sdsrm and/or held-out (default: all)")


def options(args: argparse.Namespace) -> dict[str, Any]:
    """Keyword options of :func:`~evaluation.experiments.rlasa.runner.rlasa` from the parsed
    command line.

    Raises
    ------
    ValueError
        On an unknown or repeated shape or protocol.
    ImportError
        Without the ``lasa`` extra.
    """
    from evaluation.datasets import lasa
    from evaluation.experiments.rlasa import dataset as data
    from spd_envs._validation import distinct_choices

    lasa.check_installed()  # before any work: the shapes are drawn from the LASA dataset
    shapes = getattr(args, "shapes", None)
    protocols = getattr(args, "protocol", None)
    if shapes is not None:
        distinct_choices(shapes, data.SHAPES, "--shapes", data.SHAPES)
    if protocols is not None:
        distinct_choices(protocols, PROTOCOLS, "--protocol", PROTOCOLS)
    return {"shapes": shapes, "protocols": protocols, "quick": bool(getattr(args, "quick", False)),
            "first_seed_only": getattr(args, "seeds", None) is None}
