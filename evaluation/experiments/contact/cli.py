"""The command line of ``spd-eval contact``: its options and default methods.

Kept apart from the runner so that ``spd-eval contact --help`` imports neither the
experiment nor MuJoCo (only the method registry, for the default methods).
"""

from __future__ import annotations

import argparse
from typing import Any

from evaluation.settings import Settings
from methods import registry as method_registry

__all__ = ["add_arguments", "default_methods", "options"]


def default_methods(settings: Settings | None = None, quick: bool = False) -> list[str]:
    """Every registered method (GMR and SDS-RM with 3 states / components); with
    ``quick``, SPD-DMP and the Euclidean DMP."""
    if quick:
        return ["spd-dmp", "euclidean-dmp"]
    specs = []
    for name in method_registry.available():
        entry = method_registry.entry(name)
        specs.append(f"{name}-3" if entry.spec_param else name)
    return specs


def add_arguments(group: Any) -> None:
    """The contact experiment has no options of its own beyond ``--quick``."""


def options(args: argparse.Namespace) -> dict[str, Any]:
    """``quick`` from the command line."""
    return {"quick": bool(args.quick)}
