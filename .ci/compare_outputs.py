"""Compare the CSV tables of two ``spd-eval`` output folders.

``python .ci/compare_outputs.py BEFORE AFTER [--rtol R] [--atol A]`` reads every
``*.csv`` of both folders and reports, file by file, whether the two tables
are identical once the columns that hold wall-clock *measurements* are left
out (they differ from run to run). Exits 0 when every table matches, 1
otherwise (a file only one folder has counts as a difference).

The measurement columns, and only those, are left out (each one left out is
named in the report):

- ``<what>_s`` and ``<what>_s_<median|mean|std|min|max|q1|q3|iqr>``: seconds
  measured by :func:`evaluation.timing.time_call` or ``time.perf_counter``, and
  their statistics (``train_s``, ``reproduce_s``, ``learning_s_median``,
  ``train_4_demos_s_median``, ``train_s_std`` ...); not ``paper_<what>_s`` (the
  paper's Table I, a constant) nor the counts ``<what>_s_<repeat|warmup|number>``;
- ``wall_time``: seconds per search in the ``adapt`` experiment;
- ``<what>_speedup_vs_paper`` and ``<what>_vs_spd_dmp`` (not ``paper_...``):
  ratios of measured times.

Everything else, including every error, count, label and row order, must be
equal (exactly by default; ``--rtol``/``--atol`` allow a tolerance, say which
in a report).
"""

from __future__ import annotations

import argparse
import re
import sys
from pathlib import Path

import numpy as np
import pandas as pd

MEASUREMENT = re.compile(
    r"^(?!paper_)("
    r"\w+_s|\w+_s_(median|mean|std|min|max|q1|q3|iqr)"
    r"|wall_time"
    r"|\w+_speedup_vs_paper|\w+_vs_spd_dmp"
    r")$"
)


def measurement_columns(columns: list[str]) -> list[str]:
    """The columns of ``columns`` that hold wall-clock measurements (module docstring)."""
    return [c for c in columns if MEASUREMENT.match(str(c))]


def compare_tables(before: pd.DataFrame, after: pd.DataFrame, rtol: float = 0.0,
                   atol: float = 0.0) -> tuple[list[str], list[str]]:
    """Differences between two tables without their measurement columns.

    Returns
    -------
    problems : list of str
        Empty when the tables match.
    skipped : list of str
        The measurement columns left out.
    """
    skipped = sorted(set(measurement_columns(list(before.columns)))
                     | set(measurement_columns(list(after.columns))))
    b = before.drop(columns=[c for c in skipped if c in before.columns])
    a = after.drop(columns=[c for c in skipped if c in after.columns])
    if list(b.columns) != list(a.columns):
        return [f"columns differ: {list(b.columns)} vs {list(a.columns)}"], skipped
    if b.shape != a.shape:
        return [f"shape differs: {b.shape} vs {a.shape}"], skipped
    problems = []
    for col in b.columns:
        x, y = b[col], a[col]
        if pd.api.types.is_numeric_dtype(x) and pd.api.types.is_numeric_dtype(y):
            xv, yv = x.to_numpy(dtype=float), y.to_numpy(dtype=float)
            same = np.isclose(xv, yv, rtol=rtol, atol=atol, equal_nan=True) if (rtol or atol) \
                else (xv == yv) | (np.isnan(xv) & np.isnan(yv))
            if not same.all():
                row = int(np.flatnonzero(~same)[0])
                problems.append(f"column {col!r}: {int((~same).sum())} value(s) differ, first at "
                                f"row {row}: {xv[row]!r} vs {yv[row]!r}")
        elif not x.astype(str).equals(y.astype(str)):
            row = int(np.flatnonzero((x.astype(str) != y.astype(str)).to_numpy())[0])
            problems.append(f"column {col!r} differs first at row {row}: "
                            f"{x.iloc[row]!r} vs {y.iloc[row]!r}")
    return problems, skipped


def compare_folders(before: Path, after: Path, rtol: float = 0.0,
                    atol: float = 0.0) -> tuple[bool, list[str]]:
    """Compare every CSV table of two folders; ``(all equal, report lines)``."""
    names_b = {p.name for p in before.glob("*.csv")}
    names_a = {p.name for p in after.glob("*.csv")}
    lines, ok = [], True
    for name in sorted(names_b ^ names_a):
        ok = False
        lines.append(f"DIFF  {name}: only in {before if name in names_b else after}")
    for name in sorted(names_b & names_a):
        problems, skipped = compare_tables(pd.read_csv(before / name), pd.read_csv(after / name),
                                           rtol, atol)
        note = f" (measurements left out: {', '.join(skipped)})" if skipped else ""
        if problems:
            ok = False
            lines.append(f"DIFF  {name}{note}")
            lines += [f"      {p}" for p in problems]
        else:
            lines.append(f"same  {name}{note}")
    if not names_b and not names_a:
        ok = False
        lines.append(f"no CSV tables in {before} or {after}")
    return ok, lines


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("before", type=Path)
    parser.add_argument("after", type=Path)
    parser.add_argument("--rtol", type=float, default=0.0)
    parser.add_argument("--atol", type=float, default=0.0)
    args = parser.parse_args(argv)
    for folder in (args.before, args.after):
        if not folder.is_dir():
            parser.error(f"{folder} is not a folder")
    ok, lines = compare_folders(args.before, args.after, args.rtol, args.atol)
    print("\n".join(lines))
    n_same = sum(line.startswith("same") for line in lines)
    names = {p.name for p in args.before.glob("*.csv")} | {p.name for p in args.after.glob("*.csv")}
    print(f"{'identical' if ok else 'DIFFERENT'}: {n_same} of {len(names)} tables match")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
