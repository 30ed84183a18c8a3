"""Writing results: tidy CSV, Markdown, LaTeX, and a JSON record of the run.

The output folder is written atomically (:class:`OutputFolder`): everything
goes to a hidden temporary sibling folder that is renamed to the requested
name only once every file is written, so an interrupted or failed run never
leaves a folder that looks complete.
"""

from __future__ import annotations

import datetime as _dt
import importlib.metadata
import json
import math
import os
import platform
import shutil
import sys
import tempfile
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from evaluation.parallel import MissingExtraError
from spd_envs import __version__

__all__ = [
    "FORMATS",
    "MANIFEST",
    "OutputFolder",
    "check_output_folder",
    "format_table",
    "machine_info",
    "package_versions",
    "to_latex",
    "to_markdown",
    "write_manifest",
    "write_tables",
]

#: Table formats ``spd-eval`` can write, with their file suffixes.
FORMATS: dict[str, str] = {"csv": ".csv", "markdown": ".md", "latex": ".tex"}

#: The JSON record of a run; written last, so its presence marks a complete run.
MANIFEST = "run.json"

_FLOAT_FORMAT = ".4g"


def to_markdown(df: pd.DataFrame, floatfmt: str = _FLOAT_FORMAT) -> str:
    """A GitHub Markdown table (:meth:`pandas.DataFrame.to_markdown`, needs ``tabulate``).

    Raises
    ------
    MissingExtraError
        When ``tabulate`` is not installed (``pip install 'spd-dmp[report]'``).
    """
    try:
        import tabulate  # noqa: F401
    except ImportError:
        raise MissingExtraError(
            "Markdown tables need tabulate; install it with pip install 'spd-dmp[report]'"
        ) from None
    # Blank cells, not "nan", where a statistic does not apply to a row.
    shown = df.astype(object).where(df.notna(), None)
    return shown.to_markdown(index=False, floatfmt=floatfmt, missingval="")


_LATEX_ESCAPES = {
    "\\": r"\textbackslash{}",
    "&": r"\&",
    "%": r"\%",
    "$": r"\$",
    "#": r"\#",
    "_": r"\_",
    "{": r"\{",
    "}": r"\}",
    "~": r"\textasciitilde{}",
    "^": r"\textasciicircum{}",
}


def _latex_escape(text: str) -> str:
    return "".join(_LATEX_ESCAPES.get(c, c) for c in text)


def _latex_cell(value: Any, floatfmt: str) -> str:
    if value is None or value is pd.NA:
        return "--"
    if isinstance(value, (float, np.floating)):
        if math.isnan(value):
            return "--"
        text = format(float(value), floatfmt)
        if "e" in text:
            mantissa, exponent = text.split("e")
            return f"${mantissa} \\times 10^{{{int(exponent)}}}$"
        return text
    return _latex_escape(str(value))


def to_latex(df: pd.DataFrame, floatfmt: str = _FLOAT_FORMAT, caption: str | None = None) -> str:
    """A booktabs ``tabular`` (needs ``\\usepackage{booktabs}``), without extra dependencies.

    Numbers are right-aligned, text left-aligned; floats use ``floatfmt`` and
    scientific notation is written as :math:`a \\times 10^{b}`.
    """
    align = "".join("r" if pd.api.types.is_numeric_dtype(df[c]) else "l" for c in df.columns)
    lines = []
    if caption:
        lines.append(f"% {caption}")
    lines += [
        f"\\begin{{tabular}}{{{align}}}",
        "\\toprule",
        " & ".join(_latex_escape(str(c)) for c in df.columns) + r" \\",
        "\\midrule",
    ]
    for row in df.itertuples(index=False):
        lines.append(" & ".join(_latex_cell(v, floatfmt) for v in row) + r" \\")
    lines += ["\\bottomrule", "\\end{tabular}", ""]
    return "\n".join(lines)


def format_table(df: pd.DataFrame) -> str:
    """The table as printed to stdout: Markdown when ``tabulate`` is there, plain text else."""
    try:
        return to_markdown(df)
    except MissingExtraError:
        return df.to_string(
            index=False, na_rep="", float_format=lambda x: format(x, _FLOAT_FORMAT)
        )


def write_tables(
    tables: Mapping[str, pd.DataFrame],
    folder: str | os.PathLike,
    formats: Sequence[str] = ("csv", "markdown"),
    notes: Mapping[str, str] | None = None,
) -> tuple[list[Path], list[str]]:
    """Write each table as ``<folder>/<name><suffix>`` in each format.

    CSV is always written when asked, whatever else is missing. A table's note
    (how it was measured) heads its Markdown file and is a comment in LaTeX.

    Returns
    -------
    written : list of Path
    problems : list of str
        What could not be written and what to install (e.g. Markdown without
        ``tabulate``), once per missing extra.
    """
    unknown = [f for f in formats if f not in FORMATS]
    if unknown:
        raise ValueError(f"formats must be among {list(FORMATS)}; found {unknown}")
    folder = Path(folder)
    notes = notes or {}
    written: list[Path] = []
    problems: list[str] = []
    for name, df in tables.items():
        for fmt in formats:
            path = folder / f"{name}{FORMATS[fmt]}"
            if fmt == "csv":
                df.to_csv(path, index=False, float_format="%.10g")
            elif fmt == "markdown":
                try:
                    text = to_markdown(df)
                except MissingExtraError as exc:
                    if str(exc) not in problems:
                        problems.append(str(exc))
                    continue
                note = notes.get(name)
                path.write_text((f"{note}\n\n" if note else "") + text + "\n")
            else:
                note = notes.get(name)
                path.write_text(to_latex(df, caption=f"{name}: {note}" if note else name))
            written.append(path)
    return written, problems


# --------------------------------------------------------------------------- the run record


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


def write_manifest(path: str | os.PathLike, **record: Any) -> dict[str, Any]:
    """Write the JSON record of a run: the given fields plus versions, machine and time."""
    full = {
        "created_utc": _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds"),
        "argv": sys.argv,
        **record,
        "versions": package_versions(),
        "machine": machine_info(),
    }
    full = _jsonable(full)
    Path(path).write_text(json.dumps(full, indent=2, sort_keys=False) + "\n")
    return full


# --------------------------------------------------------------------------- atomic output


def check_output_folder(out: str | os.PathLike) -> Path:
    """Check that ``out`` can receive a run's output before any work starts.

    ``out`` may not exist yet (its missing parents are created), may be an
    empty folder, or a folder written by an earlier run (it holds
    :data:`MANIFEST`), which the new run replaces.

    Returns
    -------
    Path
        ``out``, absolute.

    Raises
    ------
    ValueError
        If ``out`` is a file, a folder with other content, or its parent
        folder cannot be created or written.
    """
    path = Path(out).expanduser().absolute()
    if path.exists():
        if not path.is_dir():
            raise ValueError(
                f"output folder {str(path)!r} is an existing file; choose another --out"
            )
        if any(path.iterdir()) and not (path / MANIFEST).is_file():
            raise ValueError(
                f"output folder {str(path)!r} exists and is not an spd-eval output folder "
                f"(no {MANIFEST}); choose another --out or empty it"
            )
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        probe = tempfile.mkdtemp(prefix=f".{path.name}.check-", dir=path.parent)
    except OSError as exc:
        raise ValueError(
            f"output folder {str(path)!r} cannot be written: {exc.strerror or exc}; "
            "choose a writable --out"
        ) from None
    os.rmdir(probe)
    return path


class OutputFolder:
    """Write into a hidden temporary sibling of ``out``; publish it on success.

    Use as a context manager; :attr:`path` is where to write. On a normal exit
    the temporary folder replaces ``out`` (an earlier run's output there is
    removed); on an exception it is deleted, and ``out`` is left as it was.
    """

    def __init__(self, out: str | os.PathLike) -> None:
        self.out = check_output_folder(out)
        self.path: Path | None = None

    def __enter__(self) -> Path:
        self.path = Path(tempfile.mkdtemp(prefix=f".{self.out.name}.partial-", dir=self.out.parent))
        return self.path

    def __exit__(self, exc_type: Any, exc: Any, tb: Any) -> None:
        assert self.path is not None
        if exc_type is not None:
            shutil.rmtree(self.path, ignore_errors=True)
            return
        old = None
        if self.out.exists():
            old = Path(tempfile.mkdtemp(prefix=f".{self.out.name}.old-", dir=self.out.parent))
            os.replace(self.out, old / "previous")
        os.replace(self.path, self.out)
        mask = os.umask(0)
        os.umask(mask)
        os.chmod(self.out, 0o777 & ~mask)
        if old is not None:
            shutil.rmtree(old, ignore_errors=True)
