"""Names of a package imported on first use, so that importing the package stays cheap.

``spd-eval --help`` imports :mod:`evaluation` and the registry of experiments
only; numpy, pandas, scipy and the methods are imported when an experiment runs.
:func:`lazy_attributes` gives a package the module ``__getattr__`` of PEP 562 for
its public names, :func:`alias_modules` keeps old module paths importable
(``from evaluation.adapt import adapt``) without importing their targets first.
"""

from __future__ import annotations

import importlib
import importlib.machinery
import importlib.util
import sys
from collections.abc import Callable, Mapping
from types import ModuleType
from typing import Any

__all__ = ["alias_modules", "lazy_attributes"]


def lazy_attributes(
    package: str, attributes: Mapping[str, str]
) -> tuple[Callable[[str], Any], Callable[[], list[str]]]:
    """The ``__getattr__`` and ``__dir__`` of ``package`` for ``attributes``.

    Parameters
    ----------
    package : str
        The package's ``__name__``.
    attributes : mapping of str to str
        Public name -> ``"module:name"`` (an object of a module) or ``"module"``
        (the module itself), imported on first access and then kept in the
        package's namespace.
    """

    def __getattr__(name: str) -> Any:
        target = attributes.get(name)
        if target is None:
            raise AttributeError(f"module {package!r} has no attribute {name!r}")
        module, _, attribute = target.partition(":")
        value: Any = importlib.import_module(module)
        if attribute:
            value = getattr(value, attribute)
        setattr(sys.modules[package], name, value)
        return value

    def __dir__() -> list[str]:
        return sorted(set(vars(sys.modules[package])) | set(attributes))

    return __getattr__, __dir__


class _AliasFinder:
    """Imports an old module path as the module now at its new path (the same object).

    A meta path finder and its own loader (the protocols of :mod:`importlib.abc`,
    not subclassed: importing :mod:`importlib.abc` costs more than this module).
    """

    def __init__(self, aliases: Mapping[str, str]) -> None:
        self.aliases = dict(aliases)
        self._specs: dict[str, Any] = {}

    def find_spec(self, fullname: str, path: Any = None,
                  target: Any = None) -> importlib.machinery.ModuleSpec | None:
        if fullname not in self.aliases:
            return None
        return importlib.util.spec_from_loader(fullname, self)

    def create_module(self, spec: importlib.machinery.ModuleSpec) -> ModuleType:
        module = importlib.import_module(self.aliases[spec.name])
        self._specs[spec.name] = module.__spec__
        return module

    def exec_module(self, module: ModuleType) -> None:
        # the import system set the alias's spec on the module: give it back its own
        module.__spec__ = self._specs.pop(module.__spec__.name)


def alias_modules(aliases: Mapping[str, str]) -> None:
    """Make each old module path of ``aliases`` import the module at its new path.

    ``aliases`` maps the old dotted path to the new one; the old path gives the
    very module object of the new one (no copy), imported only when asked for.
    """
    sys.meta_path.append(_AliasFinder(aliases))
