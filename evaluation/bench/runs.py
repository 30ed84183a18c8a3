"""Benchmark of the ``spd-eval`` runs: ``python -m evaluation.bench.runs``.

Targets: the default set (the three experiments, three seeds, with figures)
in under 60 s on a 2-core machine, ``--quick`` in under 10 s.
Each run is timed end to end in this process (imports excluded) with
:func:`evaluation.timing.time_call`; the medians are printed.
"""

from __future__ import annotations

import contextlib
import io
import sys
import tempfile
from pathlib import Path

from evaluation import cli
from evaluation.bench import one_option_main
from evaluation.timing import Timing, time_call

__all__ = ["benchmark_spd_eval"]


def _run(argv: list[str]) -> None:
    with tempfile.TemporaryDirectory() as tmp, contextlib.redirect_stdout(io.StringIO()):
        code = cli.main([*argv, "--out", str(Path(tmp) / "results")])
    if code != 0:
        raise RuntimeError(f"spd-eval {' '.join(argv)} exited with {code}")


def benchmark_spd_eval(repeat: int = 3, warmup: int = 1) -> dict[str, Timing]:
    """Time ``spd-eval --quick`` and ``spd-eval`` (the default set); print the medians."""
    runs = {"spd-eval --quick": ["--quick"], "spd-eval": []}
    results = {}
    for label, argv in runs.items():
        results[label] = timing = time_call(lambda argv=argv: _run(argv), repeat=repeat,
                                            warmup=warmup)
        print(f"{label:<18} median {timing.median:7.2f} s  (min {timing.min:.2f}, "
              f"max {timing.max:.2f}, {repeat} repeats after {warmup} warm-up)")
        sys.stdout.flush()
    return results


main = one_option_main(benchmark_spd_eval, "evaluation.bench.runs", __doc__, "repeat", 3,
                       "timed runs of each")


if __name__ == "__main__":
    raise SystemExit(main())
