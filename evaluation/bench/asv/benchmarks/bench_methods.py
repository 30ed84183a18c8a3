"""The rows of ``spd-eval bench`` and the speed targets, one asv benchmark each.

``spd-eval bench`` (:mod:`evaluation.bench.study`) stays the user-facing table;
these benchmarks time the same calls on the same data so that
``asv continuous A B`` shows which of them changed between two revisions.
Every case is built in ``setup`` (untimed) from fixed seeds. The timer is the
process's CPU time (:func:`time.process_time`): on a shared machine the wall
clock counts the other jobs' time slices; the repeats are many, over several
rounds of fresh processes, so that the medians are steady.
"""

from __future__ import annotations

import time
import warnings

import numpy as np

from evaluation.bench.study import BenchConfig, _demo, _memory_case, _policy
from spd_envs import manifold

CFG = BenchConfig()
#: The methods of the ``bench_methods`` table (every registered method, GMR at 1-10 states).
METHODS = [
    "gmr-1", "gmr-4", "gmr-7", "gmr-10", "spd-dmp", "euclidean-dmp", "cholesky-dmp",
    "log-euclidean-dmp", "sds-rm", "start-conditioned", "similarity-blend", "transfer-blend",
]
#: The methods of the ``bench_scaling`` table: each once, GMR at 10 states.
SCALING_METHODS = [m for m in METHODS if m not in ("gmr-1", "gmr-4", "gmr-7")]


class _CPUTimed:
    """asv settings shared by every timed benchmark: CPU time, many repeats.

    ``repeat = (min, max, seconds)``: at least ``min`` samples per round, more
    up to ``max`` while the round lasts under ``seconds``; ``rounds`` fresh
    processes per revision, interleaved between the two of ``asv continuous``.
    """

    timer = staticmethod(time.process_time)
    repeat = (5, 20, 2.0)
    rounds = 2
    sample_time = 0.02
    warmup_time = 0.05


def _quiet() -> None:
    warnings.simplefilter("ignore")


class PaperDemo(_CPUTimed):
    """``bench_methods``: learning and reproduction of the paper's demonstration (400 x 2x2)."""

    params = [METHODS]
    param_names = ["method"]
    timeout = 120

    def setup(self, method: str) -> None:
        _quiet()
        self.demo = _demo(CFG)
        self.fitted = _policy(method).fit(self.demo)

    def time_fit(self, method: str) -> None:
        _policy(method).fit(self.demo)

    def time_reproduce(self, method: str) -> None:
        self.fitted.reproduce()


class ScalingSamples(_CPUTimed):
    """``bench_scaling``: learning and reproduction against the number of samples T."""

    params = [SCALING_METHODS, list(CFG.samples)]
    param_names = ["method", "T"]
    timeout = 300

    def setup(self, method: str, T: int) -> None:
        _quiet()
        self.demo = _demo(CFG, n_samples=T)
        self.fitted = _policy(method).fit(self.demo)

    def time_fit(self, method: str, T: int) -> None:
        _policy(method).fit(self.demo)

    def time_reproduce(self, method: str, T: int) -> None:
        self.fitted.reproduce()


class ScalingSize(_CPUTimed):
    """``bench_scaling``: learning and reproduction against the matrix size m."""

    params = [SCALING_METHODS, list(CFG.sizes)]
    param_names = ["method", "m"]
    timeout = 300

    def setup(self, method: str, m: int) -> None:
        _quiet()
        self.demo = _demo(CFG, m=m)
        try:
            self.fitted = _policy(method).fit(self.demo)
        except (ValueError, NotImplementedError):
            raise NotImplementedError(f"{method} does not handle m = {m}") from None

    def time_fit(self, method: str, m: int) -> None:
        _policy(method).fit(self.demo)

    def time_reproduce(self, method: str, m: int) -> None:
        self.fitted.reproduce()


class BatchGoals(_CPUTimed):
    """``bench_scaling`` (B): SPD-DMP reproducing B goals in one call (target: B = 1000).

    ``"1 (m, m)"`` is the row of one goal of shape (m, m) beside the batch of one.
    """

    params = [["1 (m, m)", *map(str, CFG.batches)]]
    param_names = ["B"]

    def setup(self, B: str) -> None:
        self.dmp = _policy("spd-dmp").fit(_demo(CFG))
        goals = manifold.random_spd(2, int(B.split()[0]), rng=0, cond=4.0, scale=100.0)
        self.goals = goals[0] if B == "1 (m, m)" else goals

    def time_reproduce(self, B: str) -> None:
        self.dmp.reproduce(goal=self.goals)


class SPDDMPKernels(_CPUTimed):
    """SPD-DMP's reproduction with each 2x2 loop: compiled (``auto``, the default where a
    C compiler builds it) and the Python reference, the paper's demonstration and 1000
    goals; skipped on revisions without ``reproduce(kernel=...)``."""

    params = [["auto", "python"], ["demo", "1000 goals"]]
    param_names = ["kernel", "case"]

    def setup(self, kernel: str, case: str) -> None:
        import inspect

        from methods import SPDDMP

        if "kernel" not in inspect.signature(SPDDMP.reproduce).parameters:
            raise NotImplementedError("this revision has no compiled loop")
        self.dmp = _policy("spd-dmp").fit(_demo(CFG))
        self.goals = (None if case == "demo" else
                      manifold.random_spd(2, 1000, rng=0, cond=4.0, scale=100.0))
        self.dmp.reproduce(goal=self.goals, kernel=kernel)  # loads the compiled loop, untimed

    def time_reproduce(self, kernel: str, case: str) -> None:
        self.dmp.reproduce(goal=self.goals, kernel=kernel)


class RLASAShape(_CPUTimed):
    """The R-LASA targets: one shape (4 demonstrations x 1,000 samples)."""

    params = [["gmr-10", "transfer-blend", "sds-rm"]]
    param_names = ["method"]
    timeout = 600
    repeat = (3, 10, 10.0)

    def setup(self, method: str) -> None:
        _quiet()
        from evaluation.datasets import rlasa

        self.demos = rlasa.load("Angle")
        self.fitted = _policy(method).fit(self.demos)
        # a new start at every call: the blends cache the last one
        self.starts = iter(manifold.geodesic(self.demos[0].X[0], self.demos[1].X[0],
                                             np.linspace(0.01, 0.99, 5000)))

    def time_fit(self, method: str) -> None:
        _policy(method).fit(self.demos)

    def time_reproduce_new_start(self, method: str) -> None:
        if method == "gmr-10":
            self.fitted.reproduce(self.demos[0].t)
        else:
            self.fitted.reproduce(self.demos[0].t, start=next(self.starts))


class Memory:
    """``bench_memory``: peak resident memory of the largest SPD-DMP and GMR cases.

    asv's ``peakmem`` is the process's peak RSS, setup included (the table of
    ``spd-eval bench`` also gives the growth over the case alone).
    """

    params = [["spd-dmp batch", "gmr-10 fit", "gmr-10 reproduce"]]
    param_names = ["case"]
    timeout = 300

    def setup(self, case: str) -> None:
        _quiet()
        size = max(CFG.batches) if case == "spd-dmp batch" else max(CFG.samples)
        self.call = _memory_case(case, size, CFG)

    def peakmem_case(self, case: str) -> None:
        self.call()
