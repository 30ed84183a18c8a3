"""The registry of experiments and what each one returns.

``spd-eval NAME`` runs any experiment registered here. A built-in experiment is
a folder ``evaluation/experiments/<name>/`` whose ``__init__.py`` registers it
with :func:`register_experiment`, and :mod:`evaluation.experiments` imports
every folder; another package adds one through the entry-point group
``spd_dmp.experiments`` (:data:`ENTRY_POINT_GROUP`), a module that registers
its experiment when imported::

    register_experiment("my-study", my_study, help="what it measures",
                        figures=[("my_figure", draw_my_figure, False)],
                        default_methods=("spd-dmp", "gmr-4"),
                        add_arguments=add_my_options, options=my_options)

``func(settings=None, *, methods=None, seeds=..., n_jobs=1, backend="loky",
scheduler=None, progress=None, **options)`` returns an
:class:`ExperimentResult`; ``add_arguments(group)`` adds the experiment's own
command-line options to an :mod:`argparse` argument group and
``options(args)`` turns the parsed arguments into ``func``'s keyword options
(raising ``ValueError`` on a usage error, which ``spd-eval`` reports with exit
code 2).

Each hook (``func``, ``add_arguments``, ``options``, a figure's function, a
callable ``default_methods``) may also be given as a reference
``"package.module:name"``, imported only when the hook is used: the built-in
experiments register that way, so that ``spd-eval --help`` lists them without
importing their code (numpy, pandas, scipy, the methods)::

    register_experiment("my-study", "my_package.runner:my_study", help="what it measures",
                        add_arguments="my_package.runner:add_my_options")
"""

from __future__ import annotations

import argparse
import importlib
import importlib.metadata
import inspect
import re
import warnings
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from types import ModuleType
from typing import TYPE_CHECKING, Any, Union

if TYPE_CHECKING:
    import pandas as pd

__all__ = [
    "ENTRY_POINT_GROUP",
    "Experiment",
    "Figure",
    "PluginWarning",
    "ExperimentResult",
    "resolve",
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


#: The entry-point group through which other packages add experiments to ``spd-eval``.
ENTRY_POINT_GROUP = "spd_dmp.experiments"

#: A figure of an experiment: ``(file stem, fn, takes_every)``; ``fn(tables)`` or,
#: when ``takes_every``, ``fn(tables, every)`` returns a matplotlib Figure (``fn`` may
#: be a ``"module:name"`` reference).
Figure = tuple[str, Union[Callable[..., Any], str], bool]

#: A hook: the callable itself, or ``"package.module:name"`` imported when used.
Hook = Union[Callable[..., Any], str]

#: Default methods: method specs, or a function of the settings returning them.
DefaultMethods = Union[Sequence[str], Callable[[Any], Sequence[str]], str]

_REFERENCE = re.compile(r"[A-Za-z_][\w]*(\.[A-Za-z_][\w]*)*:[A-Za-z_][\w]*(\.[A-Za-z_][\w]*)*")


class PluginWarning(UserWarning):
    """An experiment of the entry-point group could not be registered."""


def resolve(hook: Hook) -> Any:
    """The object a hook names: ``hook`` itself, or, for ``"package.module:name"``,
    ``name`` looked up in the imported module."""
    if not isinstance(hook, str):
        return hook
    module, _, attribute = hook.partition(":")
    value: Any = importlib.import_module(module)
    for part in attribute.split("."):
        value = getattr(value, part)
    return value


@dataclass(frozen=True)
class Experiment:
    """One registered experiment (see :func:`register_experiment`).

    The hooks are stored as given (a callable or a ``"module:name"``
    reference); the properties :attr:`func`, :attr:`add_arguments`,
    :attr:`options` and :attr:`figures` import a reference when first read.
    """

    name: str
    func_hook: Hook
    help: str
    in_all: bool = False
    add_arguments_hook: Hook | None = None
    options_hook: Hook | None = None
    figure_hooks: tuple[Figure, ...] = ()
    default_methods: DefaultMethods | None = None
    examples: tuple[str, ...] = ()

    @property
    def func(self) -> Callable[..., ExperimentResult]:
        """The function that runs the experiment."""
        return resolve(self.func_hook)

    @property
    def add_arguments(self) -> Callable[[Any], None] | None:
        """The hook adding the experiment's options to an argument group (or None)."""
        return None if self.add_arguments_hook is None else resolve(self.add_arguments_hook)

    @property
    def options(self) -> Callable[[argparse.Namespace], dict[str, Any]] | None:
        """The hook turning parsed arguments into ``func``'s options (or None)."""
        return None if self.options_hook is None else resolve(self.options_hook)

    @property
    def figures(self) -> tuple[tuple[str, Callable[..., Any], bool], ...]:
        """``(file stem, fn, takes_every)`` of each figure, the functions imported."""
        return tuple((stem, resolve(fn), every) for stem, fn, every in self.figure_hooks)

    @property
    def figure_stems(self) -> tuple[str, ...]:
        """The file stems of the figures (nothing imported)."""
        return tuple(stem for stem, _, _ in self.figure_hooks)

    def methods_for(self, settings: Any, quick: bool = False) -> list[str] | None:
        """The method specs the experiment runs by default under ``settings``
        (None when it registered none); ``quick`` is passed on to a function
        taking it (an experiment whose ``--quick`` runs fewer methods)."""
        if self.default_methods is None:
            return None
        specs = resolve(self.default_methods)
        if not callable(specs):
            return list(specs)
        if "quick" in inspect.signature(specs).parameters:
            return list(specs(settings, quick=quick))
        return list(specs(settings))


_EXPERIMENTS: dict[str, Experiment] = {}
_plugins_loaded = False


def register_experiment(
    name: str,
    func: Hook,
    *,
    help: str,
    figures: Sequence[Figure] = (),
    default_methods: DefaultMethods | None = None,
    add_arguments: Hook | None = None,
    options: Hook | None = None,
    in_all: bool = False,
    examples: Sequence[str] = (),
    overwrite: bool = False,
) -> None:
    """Register an experiment under its command-line name.

    Parameters
    ----------
    name : str
        The command-line name (``spd-eval NAME``); not ``all``.
    func : callable or str
        Runs the experiment and returns an :class:`ExperimentResult`; this and
        every other hook may be a ``"package.module:name"`` reference, imported
        when the hook is first used.
    help : str
        One line for ``spd-eval --help``, the first of ``spd-eval NAME --help``.
    figures : sequence of (str, callable, bool)
        The figures ``spd-eval`` draws from the experiment's tables (:data:`Figure`),
        each saved as ``<stem>.png``.
    default_methods : sequence of str or callable, optional
        The method specs ``func`` runs when given none, or a function of the
        :class:`~evaluation.settings.Settings` returning them (and taking
        ``quick=`` when ``--quick`` runs others); ``spd-eval NAME --help`` and the
        docs' table of experiments show them. ``func`` should use
        the same object, so the two cannot differ.
    add_arguments : callable, optional
        Adds the experiment's own options to the argument group it is given.
    options : callable, optional
        Parsed arguments -> ``func``'s keyword options; raises ``ValueError``
        (or ``ImportError`` for a missing extra) on a usage error.
    in_all : bool
        Whether ``spd-eval`` / ``spd-eval all`` runs it (quick experiments only).
    examples : sequence of str
        Command lines ``spd-eval NAME ...`` shown by ``spd-eval NAME --help``
        (default: one with ``--quick``).
    overwrite : bool
        Replace an earlier registration of ``name``.

    Raises
    ------
    ValueError
        On a bad or already registered name, hooks that are neither callable nor
        a ``"module:name"`` reference, malformed figures, default methods or
        examples.
    """
    if not isinstance(name, str) or not name or name == "all" or name.startswith("-"):
        raise ValueError(
            f"name must be a command-line word other than 'all'; found {name!r}"
        )
    for what, value in (("func", func), ("add_arguments", add_arguments),
                        ("options", options)):
        if value is not None and not _is_hook(value):
            raise ValueError(f"{what} of experiment {name!r} must be callable or a "
                             f"'package.module:name' reference; found {value!r}")
    if func is None:
        raise ValueError(f"func of experiment {name!r} must be callable; found None")
    figures = tuple(figures)
    for item in figures:
        if not (isinstance(item, tuple) and len(item) == 3 and isinstance(item[0], str)
                and _is_hook(item[1]) and isinstance(item[2], bool)):
            raise ValueError(
                f"figures of experiment {name!r} must be (file stem, function, takes_every) "
                f"tuples; found {item!r}"
            )
    if not (default_methods is None or _is_hook(default_methods) or (
        not isinstance(default_methods, str)
        and all(isinstance(spec, str) for spec in default_methods)
    )):
        raise ValueError(
            f"default_methods of experiment {name!r} must be a sequence of method specs, "
            f"a function of the settings or a 'module:name' reference; found {default_methods!r}"
        )
    if default_methods is not None and not _is_hook(default_methods):
        default_methods = tuple(default_methods)
    if isinstance(examples, str) or not all(
        isinstance(e, str) and e.split()[:2] == ["spd-eval", name] for e in examples
    ):
        raise ValueError(
            f"examples of experiment {name!r} must be command lines starting "
            f"'spd-eval {name}'; found {examples!r}"
        )
    if (name in _EXPERIMENTS and not overwrite
            and _EXPERIMENTS[name].func_hook not in (func, _reference_of(func))):
        raise ValueError(
            f"an experiment named {name!r} is already registered; choose another name "
            "or pass overwrite=True"
        )
    _EXPERIMENTS[name] = Experiment(name, func, str(help), bool(in_all), add_arguments,
                                    options, figures, default_methods, tuple(examples))


def _is_hook(value: Any) -> bool:
    return callable(value) or (isinstance(value, str) and _REFERENCE.fullmatch(value) is not None)


def _reference_of(func: Any) -> str | None:
    """``"module:qualname"`` of a function (a module re-registering by reference is the same)."""
    module, qualname = getattr(func, "__module__", None), getattr(func, "__qualname__", None)
    return f"{module}:{qualname}" if module and qualname else None


def _load_plugins() -> None:
    """Import the modules of the entry-point group, once, on first use."""
    global _plugins_loaded
    if _plugins_loaded:
        return
    _plugins_loaded = True
    for point in importlib.metadata.entry_points(group=ENTRY_POINT_GROUP):
        try:
            loaded = point.load()
            if point.name not in _EXPERIMENTS:
                what = loaded.__name__ if isinstance(loaded, ModuleType) else repr(loaded)
                raise ValueError(f"loading {what} registered no experiment {point.name!r}")
        except Exception as exc:  # noqa: BLE001 - one broken plugin must not hide the others
            warnings.warn(
                f"experiment {point.name!r} of entry point {point.value!r} (group "
                f"{ENTRY_POINT_GROUP!r}) was not registered: {type(exc).__name__}: {exc}",
                PluginWarning,
                stacklevel=3,
            )


def experiments() -> dict[str, Experiment]:
    """The registered experiments by name, in registration order (a copy)."""
    _load_plugins()
    return dict(_EXPERIMENTS)


def experiment(name: str) -> Experiment:
    """The experiment registered as ``name``.

    Raises
    ------
    ValueError
        If no experiment has that name.
    """
    _load_plugins()
    try:
        return _EXPERIMENTS[name]
    except (KeyError, TypeError):
        raise ValueError(
            f"experiment must be one of {list(_EXPERIMENTS)}; found {name!r}"
        ) from None


def run_experiment(name: str, settings: Any = None, **kwargs: Any) -> ExperimentResult:
    """Run the experiment registered as ``name`` with ``settings`` and ``kwargs``."""
    return experiment(name).func(settings, **kwargs)


# The built-in experiments, registered with this module (their folders' light
# ``__init__`` modules only: the runners are references, imported when they run).
importlib.import_module("evaluation.experiments")
