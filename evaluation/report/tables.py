"""Summary tables as text: Markdown, LaTeX and the console, and their files.

``spd-eval`` writes every tidy table as CSV and the summary tables also in the
``--format`` formats (:data:`FORMATS`).
"""

from __future__ import annotations

import math
import os
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from evaluation.parallel import MissingExtraError
from spd_envs._extras import install_hint

__all__ = ["FORMATS", "format_table", "to_latex", "to_markdown", "write_tables"]

#: Table formats ``spd-eval`` can write, with their file suffixes.
FORMATS: dict[str, str] = {"csv": ".csv", "markdown": ".md", "latex": ".tex"}

_FLOAT_FORMAT = ".4g"


def to_markdown(df: pd.DataFrame, floatfmt: str = _FLOAT_FORMAT) -> str:
    """A GitHub Markdown table (:meth:`pandas.DataFrame.to_markdown`, needs ``tabulate``).

    Raises
    ------
    MissingExtraError
        When ``tabulate`` is not installed (extra ``report``).
    """
    try:
        import tabulate  # noqa: F401
    except ImportError:
        raise MissingExtraError(
            f"Markdown tables need tabulate; install it with {install_hint('report')}"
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
