"""Independent trials run in parallel with joblib, locally or on a Dask cluster.

Every trial draws its randomness from its own :class:`numpy.random.SeedSequence`,
made from the user's seed (the entropy) and a stable hash of the trial's name
(the spawn key). A trial's result therefore depends only on its name and
seed, never on the backend, the number of jobs, the other trials in the
sweep, or the order in which trials finish.

Backends
--------
``"loky"`` (default)
    joblib's process pool on this machine; ``n_jobs=1`` runs in-process.
``"dask"``
    joblib's Dask backend on a ``dask.distributed`` cluster (the optional
    extra ``dask``): the scheduler at ``scheduler`` when given (a
    cluster that spans several machines; ``spd-dmp`` must be installed on its
    workers), else a ``LocalCluster`` with ``n_jobs`` single-threaded worker
    processes on the loopback interface.
"""

from __future__ import annotations

import zlib
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from spd_envs._extras import install_hint
from spd_envs._validation import positive_int

__all__ = [
    "BACKENDS",
    "MissingExtraError",
    "Trial",
    "check_backend",
    "check_scheduler",
    "run_trials",
    "trial_seed_sequence",
]

BACKENDS: tuple[str, ...] = ("loky", "dask")


class MissingExtraError(ImportError):
    """An optional dependency is missing; the message says what to install."""


@dataclass(frozen=True)
class Trial:
    """One unit of work of a sweep.

    Attributes
    ----------
    name : str
        Identifies the trial without its seed (e.g. ``"compare/gmr/4"``); it
        selects the trial's random stream.
    seed : int
        The user's seed (non-negative).
    fn : callable
        Called as ``fn(seed_sequence, **kwargs)``; must be picklable (a
        module-level function) for process-based backends.
    kwargs : dict
        Further keyword arguments of ``fn``.
    """

    name: str
    seed: int
    fn: Callable[..., Any]
    kwargs: dict[str, Any] = field(default_factory=dict)


def trial_seed_sequence(name: str, seed: int) -> np.random.SeedSequence:
    """The random stream of trial ``name`` under the user's ``seed``.

    ``SeedSequence(entropy=seed, spawn_key=(crc32(name),))``: independent
    streams for different names, reproducible across runs and machines.
    """
    seed = positive_int(seed, "seed", minimum=0)
    return np.random.SeedSequence(entropy=seed, spawn_key=(zlib.crc32(name.encode()),))


def check_backend(backend: str, scheduler: str | None = None) -> None:
    """Validate a backend choice before any work starts.

    Raises
    ------
    ValueError
        On an unknown backend, or a scheduler address with a backend other
        than ``"dask"``.
    MissingExtraError
        For ``"dask"`` when ``dask.distributed`` is not installed.
    """
    if backend not in BACKENDS:
        raise ValueError(f"backend must be one of {list(BACKENDS)}; found {backend!r}")
    if scheduler is not None and backend != "dask":
        raise ValueError(
            f"a scheduler address only applies to the dask backend; found backend {backend!r} "
            "(add --backend dask)"
        )
    if backend == "dask":
        try:
            import distributed  # noqa: F401
        except ImportError:
            raise MissingExtraError(
                "the dask backend needs dask.distributed; install it with "
                + install_hint("dask")
            ) from None
        if scheduler is not None:
            check_scheduler(scheduler)


#: Seconds :func:`check_scheduler` waits for a TCP connection to the scheduler.
SCHEDULER_TIMEOUT = 5.0


def check_scheduler(scheduler: str, timeout: float = SCHEDULER_TIMEOUT) -> None:
    """Check that a Dask scheduler address is well formed and, over TCP, reachable.

    ``tcp://`` and ``tls://`` addresses are probed with a plain TCP connection
    (``timeout`` seconds); ``inproc://`` addresses (a cluster in this process)
    are only parsed.

    Raises
    ------
    ValueError
        If the address cannot be parsed, names an unknown protocol, or nothing
        accepts connections there.
    """
    import socket

    from distributed.comm import parse_address
    from distributed.comm.addressing import get_address_host_port
    from distributed.comm.registry import backends

    remedy = "give the address the scheduler prints, e.g. --scheduler tcp://10.0.0.5:8786"
    if not isinstance(scheduler, str) or not scheduler.strip():
        raise ValueError(f"--scheduler must be a Dask scheduler address; found {scheduler!r}")
    try:
        protocol, _ = parse_address(scheduler)
        if protocol not in backends:
            raise ValueError(f"unknown protocol {protocol!r} (known: {sorted(backends)})")
        if protocol == "inproc":
            return
        host, port = get_address_host_port(scheduler)
    except ValueError as exc:
        raise ValueError(
            f"--scheduler {scheduler!r} is not a Dask scheduler address: {exc}; {remedy}"
        ) from None
    try:
        with socket.create_connection((host, port), timeout=timeout):
            pass
    except OSError as exc:
        raise ValueError(
            f"cannot reach the Dask scheduler at {scheduler!r}: {exc.strerror or exc}; start "
            "it (dask scheduler) or fix --scheduler"
        ) from None


def _run_one(index: int, fn: Callable[..., Any], ss: np.random.SeedSequence, kwargs: dict) -> Any:
    return index, fn(ss, **kwargs)


@contextmanager
def _workers_ignore_sigint() -> Iterator[None]:
    """SIGINT ignored in this process while it starts worker processes.

    The workers inherit the ignored signal (a Python process leaves an ignored
    SIGINT ignored), so Ctrl-C at a terminal, which signals the whole process
    group, interrupts this process alone; it then ends the workers, instead of
    every worker printing a traceback of its own.
    """
    import signal
    import threading

    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)


@contextmanager
def _dask_client(scheduler: str | None, n_jobs: int) -> Iterator[Any]:
    from distributed import Client, LocalCluster

    if scheduler is not None:
        with Client(scheduler) as client:
            yield client
        return
    n_workers = None if n_jobs < 0 else n_jobs
    with LocalCluster(
        n_workers=n_workers,
        threads_per_worker=1,
        host="127.0.0.1",
        # None falls back to the fixed port 8787, which may be taken: any free loopback port
        dashboard_address="127.0.0.1:0",
    ) as cluster, Client(cluster) as client:
        yield client


def run_trials(
    trials: Sequence[Trial],
    *,
    n_jobs: int = 1,
    backend: str = "loky",
    scheduler: str | None = None,
    progress: Callable[[int, int], None] | None = None,
) -> list[Any]:
    """Run trials and return their results in the order of ``trials``.

    Parameters
    ----------
    trials : sequence of Trial
    n_jobs : int
        Parallel jobs (joblib's convention: -1 for all cores); not 0. With
        ``backend="dask"`` and no scheduler, the number of local workers.
    backend : {"loky", "dask"}
    scheduler : str, optional
        Address of a running Dask scheduler (``"tcp://host:8786"``).
    progress : callable, optional
        Called as ``progress(done, total)`` in this process as trials finish.

    Returns
    -------
    list
        ``trial.fn(trial_seed_sequence(trial.name, trial.seed), **trial.kwargs)``
        for each trial.
    """
    if isinstance(n_jobs, bool) or int(n_jobs) != n_jobs or n_jobs == 0:
        raise ValueError(f"n_jobs must be a non-zero integer (-1 for all cores); found {n_jobs!r}")
    check_backend(backend, scheduler)
    names = [(t.name, t.seed) for t in trials]
    if len(set(names)) != len(names):
        raise ValueError("trials must have distinct (name, seed) pairs; found duplicates")
    tasks = [
        (i, t.fn, trial_seed_sequence(t.name, t.seed), dict(t.kwargs)) for i, t in enumerate(trials)
    ]
    total = len(tasks)
    results: list[Any] = [None] * total
    if progress is not None:
        progress(0, total)
    if total == 0:
        return results

    def collect(outputs: Any) -> None:
        for done, (index, value) in enumerate(outputs, start=1):
            results[index] = value
            if progress is not None:
                progress(done, total)

    if backend == "loky" and (n_jobs == 1 or total == 1):
        collect(_run_one(*task) for task in tasks)
        return results

    from joblib import Parallel, delayed, parallel_config

    calls = [delayed(_run_one)(*task) for task in tasks]
    if backend == "loky":
        with _workers_ignore_sigint():  # the call starts the workers and the first tasks
            outputs = Parallel(n_jobs=n_jobs, backend="loky",
                               return_as="generator_unordered")(calls)
        collect(outputs)
    else:
        with _dask_client(scheduler, n_jobs), parallel_config(backend="dask"):
            collect(Parallel(n_jobs=-1, return_as="generator_unordered")(calls))
    return results
