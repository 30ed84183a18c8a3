"""The command line of ``spd-eval manipulability``: its options and default methods.

Kept apart from the runner so that ``spd-eval manipulability --help`` imports
neither the experiment, the benchmark's data nor MuJoCo (only the method registry,
for the default methods).
"""

from __future__ import annotations

import argparse
from typing import Any

from evaluation.experiments.rlasa.cli import default_methods

__all__ = ["DEFAULT_SAMPLES", "QUICK_SAMPLES", "add_arguments", "default_methods", "options"]

#: Samples per demonstration the methods learn on (of 1,000), default and quick.
DEFAULT_SAMPLES = 100
QUICK_SAMPLES = 50


def add_arguments(group: Any) -> None:
    """``--shapes`` (shared with lasa and rlasa) and ``--samples``."""
    try:
        group.add_argument("--shapes", nargs="+", metavar="SHAPE",
                           help="shapes (default: per experiment; 'all' for the 30 in the "
                           "manipulability experiment)")
    except argparse.ArgumentError:
        pass  # lasa and rlasa define --shapes over the same names
    try:
        group.add_argument("--samples", type=int, metavar="N",
                           help="samples per demonstration (manipulability: the methods "
                           f"learn on N of 1000, default {DEFAULT_SAMPLES}, with --quick "
                           f"{QUICK_SAMPLES})")
    except argparse.ArgumentError:
        pass  # lasa defines --samples too: samples per demonstration, the same meaning


def options(args: argparse.Namespace) -> dict[str, Any]:
    """Keyword options of
    :func:`~evaluation.experiments.manipulability.runner.manipulability` from the parsed
    command line."""
    from evaluation.datasets import panda_lasa as data

    shapes = getattr(args, "shapes", None)
    if shapes is not None and shapes != ["all"]:
        for s in shapes:
            data._check_shape(s)
    return {"shapes": shapes, "samples": getattr(args, "samples", None),
            "quick": bool(getattr(args, "quick", False)),
            "first_seed_only": getattr(args, "seeds", None) is None}
