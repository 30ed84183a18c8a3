"""The registry of methods: names, labels and factories of every :class:`Policy`.

Experiments, the ``spd-eval`` command and :func:`methods.load` find methods
here and nowhere else. A method is registered once, under a name, with a
factory that returns an unfitted policy::

    methods.register("my-method", MyPolicy, label="My method")
    methods.make("my-method", alpha=2.0)        # MyPolicy(alpha=2.0)

A parametrized family keeps one name; its *spec* ``name-<int>`` sets the
family's ``spec_param``, so ``"gmr-4"`` means ``make("gmr", n_states=4)``.
Methods of other packages register through the entry-point group
``spd_dmp.methods`` (see :data:`ENTRY_POINT_GROUP`), loaded on first use.
"""

from __future__ import annotations

import importlib.metadata
import inspect
import re
import warnings
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from types import ModuleType
from typing import Any

from methods.base import Policy

__all__ = [
    "ENTRY_POINT_GROUP",
    "MethodEntry",
    "PluginWarning",
    "accepts",
    "available",
    "entry",
    "label",
    "make",
    "parse_spec",
    "policy_class",
    "register",
    "unregister",
]

#: Entry-point group of methods from other packages. Each entry point names
#: either a factory (``my-method = "my_pkg.policy:MyPolicy"``, registered under
#: the entry point's name) or a module that calls :func:`register` at import
#: (``my-method = "my_pkg.policy"``).
ENTRY_POINT_GROUP = "spd_dmp.methods"

_NAME = re.compile(r"[a-z][a-z0-9_.]*(-[a-z0-9][a-z0-9_.]*)*")
_SPEC = re.compile(r"(?P<name>.+)-(?P<value>\d+)")

Label = str | Callable[[Mapping[str, Any]], str]


class PluginWarning(UserWarning):
    """A method of another package could not be loaded (the others still are)."""


@dataclass(frozen=True)
class MethodEntry:
    """One registered method.

    Attributes
    ----------
    name : str
        The registered name.
    factory : callable
        A :class:`Policy` subclass or a callable returning an unfitted policy.
    label : str or callable or None
        What tables and figures print; a callable gets the spec's parameters.
    spec_param : str or None
        The parameter the short spec ``name-<int>`` sets.
    """

    name: str
    factory: Callable[..., Policy]
    label: Label | None = None
    spec_param: str | None = None

    def label_for(self, params: Mapping[str, Any]) -> str:
        """The label of this method with ``params``."""
        if callable(self.label):
            return str(self.label(dict(params)))
        if self.label is not None:
            return self.label
        return self.name

    @property
    def policy_class(self) -> type[Policy] | None:
        """The factory when it is a :class:`Policy` subclass, else None."""
        factory = self.factory
        return factory if inspect.isclass(factory) and issubclass(factory, Policy) else None


_ENTRIES: dict[str, MethodEntry] = {}
_plugins_loaded = False


def register(
    name: str,
    factory: Callable[..., Policy],
    *,
    label: Label | None = None,
    overwrite: bool = False,
    spec_param: str | None = None,
) -> None:
    """Register a method under ``name``.

    Parameters
    ----------
    name : str
        Lower-case words joined by hyphens (``"spd-dmp"``); not ending in
        ``-<digits>``, which is the short spec form.
    factory : Policy subclass or callable
        Called with the method's hyper-parameters as keyword arguments; returns
        an unfitted :class:`Policy`.
    label : str or callable, optional
        What tables and figures print (the name if not given); a callable gets
        the parameters of the spec (``{"n_states": 4}`` for ``"gmr-4"``).
    overwrite : bool
        Replace an earlier registration of ``name`` instead of refusing it.
    spec_param : str, optional
        The parameter set by the spec ``name-<int>``.

    Raises
    ------
    ValueError
        On a malformed or already registered name, a factory that is not
        callable, a label that is neither text nor callable, or a
        ``spec_param`` the factory does not take.
    """
    if not isinstance(name, str) or not _NAME.fullmatch(name):
        raise ValueError(
            f"name must be lower-case words joined by hyphens, such as 'my-method'; "
            f"found {name!r}"
        )
    if _SPEC.fullmatch(name):
        raise ValueError(
            f"name must not end in '-<digits>', the short spec form (as in 'gmr-4'); "
            f"found {name!r}: register the family under one name with spec_param instead"
        )
    if not callable(factory):
        raise ValueError(
            f"factory of {name!r} must be a Policy subclass or a callable returning an "
            f"unfitted Policy; found {type(factory).__name__}"
        )
    if label is not None and not (isinstance(label, str) or callable(label)):
        raise ValueError(
            f"label of {name!r} must be a str or a callable params -> str; "
            f"found {type(label).__name__}"
        )
    if spec_param is not None and not _accepts(factory, spec_param):
        raise ValueError(
            f"spec_param of {name!r} must be a keyword argument of its factory; "
            f"{getattr(factory, '__name__', factory)!r} takes no {spec_param!r}"
        )
    if name in _ENTRIES and not overwrite and _ENTRIES[name].factory is not factory:
        raise ValueError(
            f"a method named {name!r} is already registered "
            f"({_describe(_ENTRIES[name].factory)}); choose another name or pass "
            "overwrite=True to replace it"
        )
    _ENTRIES[name] = MethodEntry(name, factory, label, spec_param)


def unregister(name: str) -> None:
    """Remove a registration (for tests and interactive sessions)."""
    _ENTRIES.pop(name, None)


def available() -> list[str]:
    """The registered method names, in registration order."""
    _load_plugins()
    return list(_ENTRIES)


def entry(name: str) -> MethodEntry:
    """The registration of ``name`` (a name, not a spec).

    Raises
    ------
    ValueError
        If no method of that name is registered.
    """
    _load_plugins()
    try:
        return _ENTRIES[name]
    except (KeyError, TypeError):
        raise ValueError(
            f"method must be one of the registered methods {list(_ENTRIES)}; found {name!r} "
            "(register it with methods.register)"
        ) from None


def parse_spec(spec: str) -> tuple[str, dict[str, Any]]:
    """Split a method spec into the registered name and its parameters.

    A spec is a registered name (``"spd-dmp"``) or, for a family registered
    with ``spec_param``, ``name-<int>`` (``"gmr-4"`` gives
    ``("gmr", {"n_states": 4})``).

    Raises
    ------
    ValueError
        If ``spec`` names no registered method.
    """
    _load_plugins()
    if isinstance(spec, str):
        if spec in _ENTRIES:
            return spec, {}
        match = _SPEC.fullmatch(spec)
        if match and match["name"] in _ENTRIES:
            found = _ENTRIES[match["name"]]
            if found.spec_param is not None:
                return found.name, {found.spec_param: int(match["value"])}
    families = [f"{e.name}-<{e.spec_param}>" for e in _ENTRIES.values() if e.spec_param]
    raise ValueError(
        f"method spec must be a registered name {list(_ENTRIES)}"
        + (f" or one of {families}" if families else "")
        + f"; found {spec!r} (spd-eval --methods lists them; register new ones with "
        "methods.register)"
    )


def make(name_or_spec: str, **params: Any) -> Policy:
    """An unfitted policy of the method ``name_or_spec`` with ``params``.

    ``params`` are added to (and override) those of the spec:
    ``make("gmr-4", reg=1e-3)`` is ``RiemannianGMR(n_states=4, reg=1e-3)``.

    Raises
    ------
    ValueError
        On an unknown method, or parameters the method does not take.
    TypeError
        If the factory returns something that is not a :class:`Policy`.
    """
    name, spec_params = parse_spec(name_or_spec)
    found = _ENTRIES[name]
    try:
        policy = found.factory(**{**spec_params, **params})
    except TypeError as exc:
        if not _binds(found.factory, {**spec_params, **params}):
            raise ValueError(
                f"parameters {sorted({**spec_params, **params})} do not fit method {name!r} "
                f"({_describe(found.factory)}): {exc}"
            ) from None
        raise
    if not isinstance(policy, Policy):
        raise TypeError(
            f"the factory of method {name!r} returned a {type(policy).__name__}, not a "
            "methods.Policy; register a Policy subclass or a callable returning one"
        )
    return policy


def label(spec: str) -> str:
    """What tables and figures print for ``spec`` (``"gmr-4"`` -> ``"GMM/GMR, 4 states"``)."""
    name, params = parse_spec(spec)
    return _ENTRIES[name].label_for(params)


def policy_class(key: str) -> type[Policy]:
    """The :class:`Policy` subclass saved under ``key`` (for :func:`methods.load`).

    ``key`` is the ``method`` class attribute written by :meth:`Policy.save`,
    which a registered class sets to its registered name (or keeps as an
    older key, such as ``"spd_dmp"``).

    Raises
    ------
    ValueError
        If no registered class has that key.
    """
    _load_plugins()
    classes = [e.policy_class for e in _ENTRIES.values() if e.policy_class is not None]
    for cls in classes:
        if cls.method == key:
            return cls
    if key in _ENTRIES and _ENTRIES[key].policy_class is not None:
        return _ENTRIES[key].policy_class
    raise ValueError(
        f"no registered method is saved as {key!r}; known: {sorted(c.method for c in classes)} "
        "(register the method's class with methods.register, or install the package "
        "that provides it)"
    )


def _describe(factory: Any) -> str:
    module = getattr(factory, "__module__", "?")
    return f"{module}.{getattr(factory, '__qualname__', repr(factory))}"


def _signature(factory: Callable[..., Any]) -> inspect.Signature | None:
    try:
        return inspect.signature(factory)
    except (TypeError, ValueError):
        return None


def _accepts(factory: Callable[..., Any], param: str) -> bool:
    """Whether ``factory`` takes the keyword argument ``param`` (True when unknowable)."""
    sig = _signature(factory)
    if sig is None:
        return True
    return param in sig.parameters or any(
        p.kind is p.VAR_KEYWORD for p in sig.parameters.values()
    )


def _binds(factory: Callable[..., Any], params: dict[str, Any]) -> bool:
    sig = _signature(factory)
    if sig is None:
        return True
    try:
        sig.bind(**params)
    except TypeError:
        return False
    return True


def accepts(name_or_spec: str, param: str) -> bool:
    """Whether the method's factory takes the keyword argument ``param``."""
    name, _ = parse_spec(name_or_spec)
    return _accepts(_ENTRIES[name].factory, param)


def _load_plugins() -> None:
    """Register the methods of the entry-point group, once, on first use."""
    global _plugins_loaded
    if _plugins_loaded:
        return
    _plugins_loaded = True
    for point in importlib.metadata.entry_points(group=ENTRY_POINT_GROUP):
        try:
            loaded = point.load()
            if not isinstance(loaded, ModuleType) and point.name not in _ENTRIES:
                register(point.name, loaded)
            elif point.name not in _ENTRIES:
                raise ValueError(f"module {loaded.__name__} registered no {point.name!r}")
        except Exception as exc:  # noqa: BLE001 - one broken plugin must not hide the others
            warnings.warn(
                f"method {point.name!r} of entry point {point.value!r} (group "
                f"{ENTRY_POINT_GROUP!r}) was not registered: {type(exc).__name__}: {exc}",
                PluginWarning,
                stacklevel=3,
            )
