"""The registry of experiments and what each one returns.

``spd-eval NAME`` runs any experiment registered here; a module defining an
experiment registers it at import with :func:`register_experiment`::

    register_experiment("my-study", my_study, help="what it measures",
                        add_arguments=add_my_options, options=my_options)

``func(settings=None, *, methods=None, seeds=..., n_jobs=1, backend="loky",
scheduler=None, progress=None, **options)`` returns an
:class:`ExperimentResult`; ``add_arguments(group)`` adds the experiment's own
command-line options to an :mod:`argparse` argument group and
``options(args)`` turns the parsed arguments into ``func``'s keyword options
(raising ``ValueError`` on a usage error, which ``spd-eval`` reports with exit
code 2).
"""

from __future__ import annotations

import argparse
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import pandas as pd

__all__ = [
    "Experiment",
    "ExperimentResult",
    "experiment",
    "experiments",
    "register_experiment",
    "run_experiment",
]


@dataclass
class ExperimentResult:
    """What one experiment returns.

    Attributes
    ----------
    name : str
        The experiment's registered name (``"reproduce"``, ``"goal-switch"`` ...).
    tables : dict of str to pandas.DataFrame
        Tidy tables, written as ``<name>.csv`` (one row per method x setting x
        seed for the summaries, per sample for ``*_per_time`` and ``*_profiles``).
    summary : dict of str to pandas.DataFrame
        The tables printed by ``spd-eval`` (means over seeds), also written as
        Markdown and LaTeX.
    notes : dict of str to str
        One line per summary table saying how it was measured.
    """

    name: str
    tables: dict[str, pd.DataFrame] = field(default_factory=dict)
    summary: dict[str, pd.DataFrame] = field(default_factory=dict)
    notes: dict[str, str] = field(default_factory=dict)


@dataclass(frozen=True)
class Experiment:
    """One registered experiment (see :func:`register_experiment`)."""

    name: str
    func: Callable[..., ExperimentResult]
    help: str
    in_all: bool = False
    add_arguments: Callable[[Any], None] | None = None
    options: Callable[[argparse.Namespace], dict[str, Any]] | None = None


_EXPERIMENTS: dict[str, Experiment] = {}


def register_experiment(
    name: str,
    func: Callable[..., ExperimentResult],
    *,
    help: str,
    in_all: bool = False,
    add_arguments: Callable[[Any], None] | None = None,
    options: Callable[[argparse.Namespace], dict[str, Any]] | None = None,
    overwrite: bool = False,
) -> None:
    """Register an experiment under its command-line name.

    Parameters
    ----------
    name : str
        The command-line name (``spd-eval NAME``); not ``all``.
    func : callable
        Runs the experiment and returns an :class:`ExperimentResult`.
    help : str
        One line for ``spd-eval --help``.
    in_all : bool
        Whether ``spd-eval`` / ``spd-eval all`` runs it (quick experiments only).
    add_arguments : callable, optional
        Adds the experiment's own options to the argument group it is given.
    options : callable, optional
        Parsed arguments -> ``func``'s keyword options; raises ``ValueError``
        (or ``ImportError`` for a missing extra) on a usage error.
    overwrite : bool
        Replace an earlier registration of ``name``.

    Raises
    ------
    ValueError
        On a bad or already registered name, or hooks that are not callable.
    """
    if not isinstance(name, str) or not name or name == "all" or name.startswith("-"):
        raise ValueError(
            f"name must be a command-line word other than 'all'; found {name!r}"
        )
    for what, value in (("func", func), ("add_arguments", add_arguments),
                        ("options", options)):
        if value is not None and not callable(value):
            raise ValueError(f"{what} of experiment {name!r} must be callable; "
                             f"found {type(value).__name__}")
    if func is None:
        raise ValueError(f"func of experiment {name!r} must be callable; found None")
    if name in _EXPERIMENTS and not overwrite and _EXPERIMENTS[name].func is not func:
        raise ValueError(
            f"an experiment named {name!r} is already registered; choose another name "
            "or pass overwrite=True"
        )
    _EXPERIMENTS[name] = Experiment(name, func, str(help), bool(in_all), add_arguments,
                                    options)


def experiments() -> dict[str, Experiment]:
    """The registered experiments by name, in registration order (a copy)."""
    return dict(_EXPERIMENTS)


def experiment(name: str) -> Experiment:
    """The experiment registered as ``name``.

    Raises
    ------
    ValueError
        If no experiment has that name.
    """
    try:
        return _EXPERIMENTS[name]
    except (KeyError, TypeError):
        raise ValueError(
            f"experiment must be one of {list(_EXPERIMENTS)}; found {name!r}"
        ) from None


def run_experiment(name: str, settings: Any = None, **kwargs: Any) -> ExperimentResult:
    """Run the experiment registered as ``name`` with ``settings`` and ``kwargs``."""
    return experiment(name).func(settings, **kwargs)
