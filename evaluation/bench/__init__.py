"""Benchmarks, all timed with :func:`evaluation.timing.time_call`.

- ``spd-eval bench`` (``python -m evaluation.bench``): the study
  (:mod:`evaluation.bench.study`): every registered method, scaling, environment, memory
- ``python -m evaluation.bench.geometry``: batched geometry against naive ``eigh`` calls
- ``python -m evaluation.bench.methods``: SPD-DMP and GMR on the paper's demonstration
- ``python -m evaluation.bench.baselines``: the four DMPs (SPD-DMP and the baselines)
- ``python -m evaluation.bench.env``: the environment's step
- ``python -m evaluation.bench.vector_env``: the vectorized environment against sync
- ``python -m evaluation.bench.sds_rm``: SDS-RM at the size of an R-LASA shape
- ``python -m evaluation.bench.runs``: ``spd-eval --quick`` and ``spd-eval`` end to end
- ``python -m evaluation.bench.against OLD_TREE``: the speed targets and the rows of
  ``spd-eval bench`` in this tree and an older one, alternated, with their ratios
- ``python -m evaluation.bench.floor``: SPD-DMP's rollout and the vectorized
  environment's step against compiled loops of the same arithmetic
- ``python -m evaluation.bench.ppo_threads``: PPO by torch thread count (extra ``rl``)
"""

from __future__ import annotations

import argparse
from collections.abc import Callable, Sequence

__all__ = ["machine_line", "one_option_main"]


def machine_line(**versions: str) -> str:
    """The line a benchmark prints first: CPU model, usable cores, numpy and ``versions``."""
    import numpy as np

    from evaluation.report import machine_info

    info = machine_info()
    extra = "".join(f", {name} {version}" for name, version in versions.items())
    return (f"machine: {info['cpu_model']}, {info['usable_cpus']} usable cores, "
            f"numpy {np.__version__}{extra}")


def one_option_main(
    benchmark: Callable[..., object], module: str, doc: str, option: str, default: int, help: str
) -> Callable[[Sequence[str] | None], int]:
    """The ``main(argv)`` of a benchmark module with one integer option.

    ``python -m <module> [--<option> N]`` calls ``benchmark(<option>=N)`` and
    exits with 0; the description is the first line of ``doc``.
    """

    def main(argv: Sequence[str] | None = None) -> int:
        parser = argparse.ArgumentParser(prog=f"python -m {module}",
                                         description=doc.splitlines()[0])
        parser.add_argument(f"--{option}", type=int, default=default, help=help)
        args = parser.parse_args(argv)
        benchmark(**{option: getattr(args, option)})
        return 0

    main.__doc__ = f"Entry point of ``python -m {module}``."
    return main
