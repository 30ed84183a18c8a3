"""How to install an optional dependency, read from the package's own metadata.

The package is installed from a clone, not from an index, so a hint names what
PyPI serves (the extra's requirements) rather than ``spd-dmp[extra]``.
"""

from __future__ import annotations

import importlib.metadata

DISTRIBUTION = "spd-dmp"


def extra_requirements(extra: str) -> list[str] | None:
    """The requirements of an extra as the installed metadata declares them.

    None when the package's metadata is not installed (a source tree that was
    never installed).

    Raises
    ------
    ValueError
        If the metadata is installed and declares no extra of that name.
    """
    try:
        requires = importlib.metadata.requires(DISTRIBUTION) or []
    except importlib.metadata.PackageNotFoundError:
        return None
    marker = f'extra == "{extra}"'
    found = [r.split(";")[0].strip() for r in requires if marker in r]
    if not found:
        known = sorted({r.split('extra == "')[1].rstrip('"') for r in requires if "extra ==" in r})
        raise ValueError(f"extra must be one of {known}; found {extra!r}")
    return found


def install_hint(extra: str) -> str:
    """``python -m pip install "matplotlib>=3.7" (extra "plot")`` for ``extra="plot"``.

    The clone's ``python -m pip install ".[extra]"`` when the metadata is not
    installed.
    """
    requirements = extra_requirements(extra)
    if requirements is None:
        return f'python -m pip install ".[{extra}]" (from a clone of spd-dmp)'
    return "python -m pip install " + " ".join(f'"{r}"' for r in requirements) + (
        f' (extra "{extra}")'
    )
