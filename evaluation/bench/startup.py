"""Start-up time of the command line: ``python -m evaluation.bench.startup``.

Runs ``python -m evaluation ARGS`` (``--help`` by default) ``--repeat`` times, each
in a fresh interpreter, and prints the median, minimum and maximum wall times with
the machine's load averages; the first run of each tree is untimed (it fills the
file cache). ``--against DIR`` times another source tree too (an older checkout:
``git archive <commit> | tar -x -C DIR``), the two alternated run by run so that
the load of a shared machine weighs on both, and prints the ratio of the medians.
Each tree is put first on ``PYTHONPATH``; both run with this interpreter and its
installed dependencies.
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import time
from collections.abc import Sequence
from pathlib import Path

__all__ = ["main", "time_command"]

#: The source tree of this package.
HERE = Path(__file__).resolve().parents[2]


def time_command(tree: Path, args: Sequence[str]) -> float:
    """Wall time (s) of one ``python -m evaluation args`` with ``tree`` first on the path.

    Raises
    ------
    RuntimeError
        If the command fails (its stderr in the message).
    """
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(
        [str(tree), *filter(None, [os.environ.get("PYTHONPATH")])])}
    tic = time.perf_counter()
    # cwd=tree: ``python -m`` puts the working directory before PYTHONPATH, so run
    # from a source tree it would time that tree's evaluation for both
    run = subprocess.run([sys.executable, "-m", "evaluation", *args], env=env, cwd=tree,
                         capture_output=True, text=True)
    elapsed = time.perf_counter() - tic
    if run.returncode != 0:
        raise RuntimeError(f"python -m evaluation {' '.join(args)} with {tree} failed "
                           f"(exit {run.returncode}): {run.stderr.strip()[-500:]}")
    return elapsed


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m evaluation.bench.startup",
                                     description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=15,
                        help="timed runs per tree (default: 15)")
    parser.add_argument("--against", type=Path, metavar="DIR",
                        help="another source tree to time beside this one, alternated")
    parser.add_argument("args", nargs="*", default=["--help"], metavar="ARG",
                        help="arguments of spd-eval (default: --help; put them after --)")
    args = parser.parse_args(argv)
    if args.repeat < 1:
        parser.error(f"--repeat must be >= 1; found {args.repeat}")
    trees = {"this tree": HERE}
    if args.against is not None:
        if not (args.against / "evaluation" / "__init__.py").is_file():
            parser.error(f"--against must be a source tree holding evaluation/; found "
                         f"{args.against}")
        trees = {f"against {args.against}": args.against.resolve(), **trees}
    command = " ".join(["python -m evaluation", *args.args])
    print(f"{command}: {args.repeat} fresh interpreters per tree, "
          f"{os.cpu_count()} cores, load {os.getloadavg()}")
    times: dict[str, list[float]] = {name: [] for name in trees}
    for _ in range(args.repeat + 1):
        for name, tree in trees.items():
            times[name].append(time_command(tree, args.args))
    for name, runs in times.items():
        timed = runs[1:]
        print(f"{name:>{max(map(len, trees))}}: median {statistics.median(timed):.3f} s, "
              f"min {min(timed):.3f}, max {max(timed):.3f}")
    if len(trees) == 2:
        old, new = (statistics.median(runs[1:]) for runs in times.values())
        print(f"ratio of the medians (against / this tree): {old / new:.1f}")
    print(f"load after: {os.getloadavg()}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
