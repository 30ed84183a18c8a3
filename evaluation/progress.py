"""Progress of long work on a stream: a bar on a terminal, a line every few seconds in a log.

:class:`Progress` is the ``progress(done, total)`` callback of
:func:`evaluation.parallel.run_trials`. On a terminal it redraws one bar; when the
stream is not a terminal (a log file, CI) it writes a line when the work starts,
every ``interval`` seconds while it runs (from a background thread, so a single
trial of 20 minutes still reports) and when it ends. Each line says what runs, how
far it is and the estimated time left, from the mean time per finished trial::

    adapt: 1/3 trials done, 412 s elapsed, about 824 s left
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable
from typing import TextIO

__all__ = ["Progress"]


def _seconds(s: float) -> str:
    if s < 90:
        return f"{s:.0f} s"
    if s < 5400:
        return f"{s / 60:.1f} min"
    return f"{s / 3600:.1f} h"


class Progress:
    """``progress(done, total)`` callback writing to ``stream``.

    Parameters
    ----------
    stream : text stream
        Where to write (``sys.stderr`` in ``spd-eval``).
    interval : float
        Seconds between two lines when ``stream`` is not a terminal, > 0.
    enabled : bool
        False writes nothing (``spd-eval --quiet``).
    clock : callable
        Monotonic time in seconds (a test substitutes its own).

    Attributes
    ----------
    label : str
        What runs (the experiment's name), the start of every line.
    """

    def __init__(self, stream: TextIO, *, interval: float = 5.0, enabled: bool = True,
                 clock: Callable[[], float] = time.monotonic) -> None:
        if not interval > 0:
            raise ValueError(f"interval must be > 0 seconds; found {interval!r}")
        self.stream = stream
        self.interval = float(interval)
        self.enabled = bool(enabled)
        self.tty = bool(getattr(stream, "isatty", lambda: False)())
        self.clock = clock
        self.label = ""
        self._done = self._total = 0
        self._start = 0.0
        self._lock = threading.Lock()
        self._stop: threading.Event | None = None

    def status(self) -> str:
        """``"label: done/total trials done, elapsed, about ... left"``."""
        elapsed = self.clock() - self._start
        text = f"{self.label}: {self._done}/{self._total} trials done, {_seconds(elapsed)} elapsed"
        if 0 < self._done < self._total:
            left = elapsed / self._done * (self._total - self._done)
            text += f", about {_seconds(left)} left"
        return text

    def _write(self) -> None:
        with self._lock:
            if self.tty:
                width = 30
                filled = width * self._done // max(self._total, 1)
                bar = "#" * filled + "." * (width - filled)
                self.stream.write(f"\r[{bar}] {self.status()}\033[K")
                if self._done == self._total:
                    self.stream.write("\n")
            else:
                self.stream.write(self.status() + "\n")
            self.stream.flush()

    def _heartbeat(self, stop: threading.Event) -> None:
        while not stop.wait(1.0 if self.tty else self.interval):
            self._write()

    def __call__(self, done: int, total: int) -> None:
        if not self.enabled:
            return
        if done == 0 or self._stop is None:
            self.close()
            self._start = self.clock()
            self._stop = threading.Event()
            threading.Thread(target=self._heartbeat, args=(self._stop,), daemon=True).start()
        self._done, self._total = done, total
        if self.tty or done in (0, total):
            self._write()
        if done >= total:
            self.close()

    def close(self) -> None:
        """Stop the background lines (idempotent)."""
        if self._stop is not None:
            self._stop.set()
            self._stop = None
