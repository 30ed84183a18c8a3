"""The JSON record of a run (``run.json``): versions, machine, settings and files.

Written last, so its presence marks a complete run; its ``output_files`` list
is what lets a later run replace the folder (:mod:`evaluation.report.output`).
"""

from __future__ import annotations

import datetime as _dt
import importlib.metadata
import json
import os
import platform
import sys
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any

import numpy as np

from spd_envs import __version__

__all__ = ["MANIFEST", "WRITTEN_BY", "listed_files", "machine_info", "package_versions",
           "write_manifest"]

#: The JSON record of a run; written last, so its presence marks a complete run.
MANIFEST = "run.json"
#: ``written_by`` of a manifest: with ``output_files``, what marks a folder as ours.
WRITTEN_BY = "spd-eval"


def package_versions(
    names: Iterable[str] = (
        "spd-dmp", "numpy", "scipy", "pandas", "scikit-learn", "gymnasium", "joblib",
        "matplotlib", "tabulate", "dask", "distributed", "threadpoolctl",
    ),
) -> dict[str, str | None]:
    """Installed versions (``None`` when not installed), plus Python's."""
    versions: dict[str, str | None] = {"python": platform.python_version()}
    for name in names:
        try:
            versions[name] = importlib.metadata.version(name)
        except importlib.metadata.PackageNotFoundError:
            versions[name] = None
    if versions.get("spd-dmp") is None:
        versions["spd-dmp"] = f"{__version__} (not installed; from source)"
    return versions


def _cpu_model() -> str:
    try:
        with open("/proc/cpuinfo") as fh:
            for line in fh:
                if line.lower().startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def _blas() -> list[dict[str, Any]]:
    try:
        from threadpoolctl import threadpool_info
    except ImportError:
        return []
    keys = ("user_api", "internal_api", "version", "num_threads", "threading_layer", "architecture")
    return [{k: lib.get(k) for k in keys} for lib in threadpool_info()]


def machine_info() -> dict[str, Any]:
    """The machine: OS, CPU model, logical cores, and the BLAS/OpenMP libraries in use."""
    return {
        "platform": platform.platform(),
        "machine": platform.machine(),
        "cpu_model": _cpu_model(),
        "logical_cpus": os.cpu_count(),
        "usable_cpus": len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else None,
        "python_implementation": platform.python_implementation(),
        "blas": _blas(),
    }


def _jsonable(value: Any) -> Any:
    if isinstance(value, Mapping):
        return {str(k): _jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_jsonable(v) for v in value]
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, Path):
        return str(value)
    return value


def listed_files(folder: Path) -> list[str]:
    """Every file and symbolic link under ``folder``, as sorted POSIX paths relative to it."""
    found = []
    for root, dirs, files in os.walk(folder):
        base = Path(root)
        for name in files + [d for d in dirs if (base / d).is_symlink()]:
            found.append((base / name).relative_to(folder).as_posix())
    return sorted(found)


def write_manifest(path: str | os.PathLike, **record: Any) -> dict[str, Any]:
    """Write the JSON record of a run: the given fields plus versions, machine and time.

    Written last: its ``output_files`` lists every file of the folder (itself
    included), the only files a later run into the same ``--out`` may remove.
    """
    path = Path(path)
    full = {
        "created_utc": _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds"),
        "argv": sys.argv,
        **record,
        "versions": package_versions(),
        "machine": machine_info(),
        "written_by": WRITTEN_BY,
        "output_files": sorted({*listed_files(path.parent), path.name}),
    }
    full = _jsonable(full)
    path.write_text(json.dumps(full, indent=2, sort_keys=False) + "\n")
    return full
