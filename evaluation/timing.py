"""Wall-clock timing with warm-up and the spread over repeats.

This is what the timing tables of ``spd-eval`` use. Calls are timed one at a
time in the calling process (never inside parallel workers, whose timings
would depend on the load of the machine).
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

__all__ = ["Timing", "time_call"]


@dataclass(frozen=True)
class Timing:
    """Timings of one callable, in seconds per call.

    Attributes
    ----------
    median, min, max : float
        Over the repeats.
    q1, q3 : float
        First and third quartiles; ``iqr = q3 - q1``.
    repeat, warmup, number : int
        Timed repeats, untimed warm-up calls, calls per repeat.
    times : tuple of float
        Seconds per call of each repeat, in the order measured.
    """

    median: float
    min: float
    max: float
    q1: float
    q3: float
    repeat: int
    warmup: int
    number: int
    times: tuple[float, ...]

    @property
    def iqr(self) -> float:
        """Inter-quartile range ``q3 - q1``."""
        return self.q3 - self.q1

    def as_dict(self, prefix: str = "") -> dict[str, Any]:
        """The statistics (not the raw times) as ``{prefix + name: value}``."""
        d = asdict(self)
        d.pop("times")
        d["iqr"] = self.iqr
        return {f"{prefix}{k}": v for k, v in d.items()}


def _count(value: int, name: str, minimum: int) -> int:
    if isinstance(value, bool) or int(value) != value or value < minimum:
        raise ValueError(f"{name} must be an integer >= {minimum}; found {value!r}")
    return int(value)


def time_call(
    fn: Callable[[], Any],
    repeat: int = 7,
    warmup: int = 1,
    number: int = 1,
    setup: Callable[[], Any] | None = None,
) -> Timing:
    """Time ``fn()`` with :func:`time.perf_counter`.

    ``fn`` is first called ``warmup`` times untimed (caches, lazy imports,
    allocations), then ``repeat`` times ``number`` calls are timed; each repeat
    gives :math:`(t_{end} - t_{start}) / number` seconds per call.

    Parameters
    ----------
    fn : callable
        Called without arguments; its result is discarded.
    repeat : int
        Timed repeats (>= 1).
    warmup : int
        Untimed calls before the first repeat (>= 0).
    number : int
        Calls per repeat (>= 1); raise it for calls of a few microseconds.
    setup : callable, optional
        Called untimed before each warm-up call and each timed repeat (say, an
        environment's ``reset`` before an episode of timed steps).

    Returns
    -------
    Timing
    """
    if not callable(fn):
        raise ValueError(f"fn must be callable with no arguments; found {type(fn).__name__}")
    repeat = _count(repeat, "repeat", 1)
    warmup = _count(warmup, "warmup", 0)
    number = _count(number, "number", 1)
    if setup is not None and not callable(setup):
        raise ValueError(f"setup must be callable or None; found {type(setup).__name__}")
    prepare = setup or (lambda: None)
    for _ in range(warmup):
        prepare()
        fn()
    times = []
    for _ in range(repeat):
        prepare()
        start = time.perf_counter()
        for _ in range(number):
            fn()
        times.append((time.perf_counter() - start) / number)
    arr = np.asarray(times)
    q1, med, q3 = np.percentile(arr, [25.0, 50.0, 75.0])
    return Timing(
        median=float(med),
        min=float(arr.min()),
        max=float(arr.max()),
        q1=float(q1),
        q3=float(q3),
        repeat=repeat,
        warmup=warmup,
        number=number,
        times=tuple(float(x) for x in times),
    )
