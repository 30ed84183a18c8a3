"""The command line of ``spd-eval lasa``: its options and default methods.

Kept apart from the runner so that ``spd-eval lasa --help`` imports none of the
experiment's code nor the dataset.
"""

from __future__ import annotations

import argparse
from typing import Any

from evaluation.settings import DMP_METHODS, Settings

__all__ = ["DEFAULT_FIGURE_SHAPES", "KIND_CHOICES", "add_arguments", "default_methods",
           "options"]

#: Shapes drawn by :func:`~evaluation.experiments.lasa.figures.figure_lasa_ellipses`
#: when selected (a smooth S, sharp corners, loops).
DEFAULT_FIGURE_SHAPES: tuple[str, ...] = ("Sshape", "Zshape", "heee")


def default_methods(settings: Settings) -> list[str]:
    """The methods compared by default: the four DMPs, then GMR with each number of
    states of ``settings.lasa_gmr_states``."""
    return list(DMP_METHODS) + [f"gmr-{k}" for k in settings.lasa_gmr_states]


KIND_CHOICES = ("manipulability", "stiffness")


def _demo_index(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"expected a demonstration index 0-6, found {text!r}"
        ) from None
    if not 0 <= value <= 6:
        raise argparse.ArgumentTypeError(f"demonstration indices are 0-6, found {value}")
    return value


def add_arguments(group: Any) -> None:
    """Add ``--shapes``, ``--kind``, ``--demos`` and ``--samples`` to ``group``."""
    group.add_argument("--shapes", nargs="+", metavar="SHAPE",
                       help="LASA shapes (default: all 30; with --quick: Sshape Zshape heee)")
    group.add_argument("--kind", nargs="+", choices=KIND_CHOICES, metavar="KIND",
                       help="manipulability and/or stiffness (default: both)")
    group.add_argument("--demos", nargs="+", type=_demo_index, metavar="K",
                       help="demonstrations used, 0-6 (default: all 7)")
    group.add_argument("--samples", type=int, metavar="T",
                       help="samples per demonstration after resampling (default: 100, "
                       "with --quick: 60; the DMPs' default gains need about 60 or more)")


def options(args: argparse.Namespace) -> dict[str, Any]:
    """Validated keyword arguments of :func:`~evaluation.experiments.lasa.runner.lasa` from
    the parsed command line.

    Raises
    ------
    ImportError
        Without the optional extra ``lasa`` (the message gives the install command).
    ValueError
        On an unknown shape, repeated values or too few samples.
    """
    from evaluation.datasets import lasa as lasa_data

    names = lasa_data.shape_names()
    shapes = args.shapes
    if shapes is not None:
        unknown = [s for s in shapes if s not in names]
        if unknown or len(set(shapes)) != len(shapes):
            raise ValueError(
                f"--shapes must be distinct LASA shapes from {names}; found {shapes}"
            )
    elif args.quick:
        shapes = list(DEFAULT_FIGURE_SHAPES)
    for flag, values in (("--kind", args.kind), ("--demos", args.demos)):
        if values is not None and len(set(values)) != len(values):
            raise ValueError(f"{flag} values must be distinct; found {values}")
    samples = args.samples if args.samples is not None else (60 if args.quick else 100)
    if samples < 3:
        raise ValueError(f"--samples must be >= 3; found {samples}")
    return {
        "shapes": shapes,
        "kinds": args.kind,
        "demos": args.demos,
        "n_samples": samples,
        "timing_repeat": 1 if args.quick else 3,
    }
