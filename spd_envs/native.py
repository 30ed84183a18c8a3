"""Optional compiled kernels: build a C source on first use, cache it, load it.

A kernel is one C source shipped as package data. :func:`load_library` compiles
it with the system's C compiler into a shared library, caches it per user and
loads it with :mod:`ctypes`; every user of a kernel keeps a pure-Python
reference of the same arithmetic and selects between them with
:func:`resolve_choice` and :func:`select`:

- ``"auto"``: the compiled kernel where it builds and loads, else the Python
  path, with the reason kept and one :class:`UserWarning` (:func:`warn_fallback`);
- ``"python"``: the Python path;
- ``"c"``: the compiled kernel, or an error naming why it is unavailable.

The cache: ``$SPD_ENVS_CACHE_DIR``, else ``$XDG_CACHE_HOME/spd-dmp``, else
``~/.cache/spd-dmp``; one shared library ``<name>-<key>.so`` per key, the hash
of the source, the caller's extra key parts (e.g. a library version), the
platform, the Python implementation and the whole compiler command. The
library is compiled in a temporary directory of the cache and renamed into
place (parallel workers never see half a file), under a file lock so that
they do not all compile it. The compiler: ``$CC`` (split as a shell would),
else the first of ``cc``, ``gcc`` and ``clang`` on the ``PATH``.
"""

from __future__ import annotations

import contextlib
import ctypes
import hashlib
import os
import shlex
import shutil
import subprocess
import sys
import sysconfig
import tempfile
import threading
import warnings
from collections.abc import Callable, Iterator, Sequence
from pathlib import Path
from typing import TypeVar

__all__ = [
    "CACHE_DIR_ENV",
    "CHOICES",
    "DEFAULT_FLAGS",
    "NativeUnavailable",
    "cache_dir",
    "compiler",
    "load_library",
    "resolve_choice",
    "select",
    "warn_fallback",
]

#: Environment variable naming the cache directory of the compiled kernels.
CACHE_DIR_ENV = "SPD_ENVS_CACHE_DIR"
#: The kernel choices: compiled where available, the Python path, compiled or an error.
CHOICES = ("auto", "python", "c")
#: Compile flags: optimized, and no fused multiply-adds (nor ``-ffast-math``), so
#: that the compiled arithmetic rounds as the Python and numpy reference does.
DEFAULT_FLAGS = ("-O2", "-std=c99", "-shared", "-fPIC", "-ffp-contract=off")
_SUFFIX = ".dylib" if sys.platform == "darwin" else ".so"

T = TypeVar("T")


class NativeUnavailable(RuntimeError):
    """A compiled kernel cannot be built or loaded here (the message says why)."""


def resolve_choice(value: str | None, *, argument: str, env_var: str) -> str:
    """The kernel asked for: ``value``, else ``$env_var``, else ``"auto"``.

    Raises
    ------
    ValueError
        Naming ``argument`` (or ``env_var``) if the choice is not one of :data:`CHOICES`.
    """
    source = argument
    if value is None:
        value = os.environ.get(env_var) or "auto"
        source = f"the environment variable {env_var}"
    if not isinstance(value, str) or value.lower() not in CHOICES:
        raise ValueError(
            f"{source} must be one of {', '.join(map(repr, CHOICES))}; found {value!r}"
        )
    return value.lower()


def select(
    choice: str,
    load: Callable[[], T],
    *,
    argument: str,
    warn: Callable[[str], None],
    error: type[NativeUnavailable] = NativeUnavailable,
) -> tuple[T | None, str | None]:
    """The compiled kernel for a resolved ``choice``, or ``None`` and the reason.

    ``"python"`` gives ``(None, None)`` without loading; ``"auto"`` gives the
    result of ``load()``, or ``None`` and the reason after calling ``warn(reason)``;
    ``"c"`` gives ``load()`` or raises ``error`` saying that ``argument='c'``
    was asked for and why it is unavailable.
    """
    if choice == "python":
        return None, None
    try:
        return load(), None
    except NativeUnavailable as exc:
        if choice == "c":
            raise error(f"{argument}='c' was asked for, but {exc}") from None
        warn(str(exc))
        return None, str(exc)


def cache_dir() -> Path:
    """Directory of the compiled kernels' cache (see the module's docstring)."""
    if os.environ.get(CACHE_DIR_ENV):
        return Path(os.environ[CACHE_DIR_ENV])
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return Path(base) / "spd-dmp"


def compiler(error: type[NativeUnavailable] = NativeUnavailable) -> list[str]:
    """The C compiler's command: ``$CC``, else ``cc``, ``gcc`` or ``clang`` on the ``PATH``."""
    if os.environ.get("CC"):
        command = shlex.split(os.environ["CC"])
        if command and shutil.which(command[0]):
            return command
        raise error(f"the C compiler named by $CC ({os.environ['CC']!r}) was not found")
    for name in ("cc", "gcc", "clang"):
        path = shutil.which(name)
        if path:
            return [path]
    raise error("no C compiler found (looked for $CC, cc, gcc and clang)")


_loaded: dict[str, ctypes.CDLL | NativeUnavailable] = {}
_lock = threading.Lock()


def load_library(
    name: str,
    source: bytes,
    *,
    flags: Sequence[str] = DEFAULT_FLAGS,
    link: Sequence[str] = ("-lm",),
    key: Sequence[bytes | str] = (),
    configure: Callable[[ctypes.CDLL, Path], None] | None = None,
    error: type[NativeUnavailable] = NativeUnavailable,
) -> ctypes.CDLL:
    """The shared library of the C ``source``, from the cache or compiled into it first.

    The compiler runs as ``<compiler> *flags <name>.c -o <library> *link`` (link
    inputs after the source: linkers resolve symbols left to right). Once per
    process and cache file, the library is loaded and passed to
    ``configure(library, path)``, which sets the functions' ctypes signatures
    and may check the library (raising ``error`` to refuse it); the result, or
    the failure, is kept for the next calls.

    Parameters
    ----------
    name : str
        Stem of the cached file and of the compiled source, e.g. ``"compiled_loop"``.
    source : bytes
        The C source.
    flags, link : sequence of str
        Compiler arguments before the source and after the output.
    key : sequence of bytes or str
        What else the library depends on (a library's version), hashed into the key.
    configure : callable, optional
        Called once on the loaded library.
    error : type
        The :class:`NativeUnavailable` subclass raised.

    Raises
    ------
    NativeUnavailable
        Of type ``error``, with the reason: not POSIX, no compiler, an unwritable
        cache, a compile or load failure, or ``configure``'s refusal.
    """
    if os.name != "posix":
        raise error(f"compiled kernels are built on POSIX systems only, not {os.name!r}")
    command = [*compiler(error), *flags, "{source}", "-o", "{output}", *link]
    parts = [part.encode() if isinstance(part, str) else part for part in key]
    digest = hashlib.sha256(
        b"\0".join([
            source, *parts, sysconfig.get_platform().encode(),
            sys.implementation.name.encode(), " ".join(command).encode(),
        ])
    ).hexdigest()[:20]
    target = cache_dir() / f"{name}-{digest}{_SUFFIX}"
    with _lock:
        found = _loaded.get(str(target))
        if found is None:
            try:
                found = _open(name, target, source, command, error)
                if configure is not None:
                    configure(found, target)
            except NativeUnavailable as exc:
                found = exc
            _loaded[str(target)] = found
    if isinstance(found, NativeUnavailable):
        raise found
    return found


def _open(name: str, target: Path, source: bytes, command: list[str],
          error: type[NativeUnavailable]) -> ctypes.CDLL:
    if not target.is_file():
        try:
            target.parent.mkdir(parents=True, exist_ok=True)
            with _locked(target.parent / f".{name}.lock"):
                if not target.is_file():  # another worker may have built it meanwhile
                    _build(name, target, source, command, error)
        except OSError as exc:
            raise error(
                f"the cache directory {target.parent} is not writable ({exc}); "
                f"set {CACHE_DIR_ENV} to a writable directory"
            ) from exc
    try:
        return ctypes.CDLL(str(target))
    except OSError as exc:
        raise error(f"loading {target} failed: {exc}") from exc


def _build(name: str, path: Path, source: bytes, command: list[str],
           error: type[NativeUnavailable]) -> None:
    """Compile ``source`` with ``command`` to ``path``: a temporary file, then a rename."""
    with tempfile.TemporaryDirectory(dir=path.parent, prefix=".build-") as tmp:
        src = Path(tmp) / f"{name}.c"
        src.write_bytes(source)
        out = Path(tmp) / path.name
        names = {"{source}": str(src), "{output}": str(out)}
        try:
            done = subprocess.run(
                [names.get(arg, arg) for arg in command], capture_output=True, text=True,
                timeout=120,
            )
        except (OSError, subprocess.TimeoutExpired) as exc:
            raise error(f"the C compiler {command[0]!r} failed: {exc}") from exc
        if done.returncode != 0 or not out.is_file():
            tail = (done.stderr or done.stdout).strip()[-800:]
            raise error(f"compiling {name}.c failed (exit status {done.returncode}): {tail}")
        os.replace(out, path)


@contextlib.contextmanager
def _locked(lock_path: Path) -> Iterator[None]:
    """An exclusive lock on ``lock_path`` (none where ``fcntl`` is missing)."""
    try:
        import fcntl
    except ImportError:  # pragma: no cover - not POSIX
        yield
        return
    with open(lock_path, "a") as handle:
        fcntl.flock(handle, fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(handle, fcntl.LOCK_UN)


_warned: set[tuple[str, str]] = set()


def warn_fallback(what: str, reason: str, *, env_var: str, instead: str = "the Python path",
                  stacklevel: int = 2) -> None:
    """Warn once per process that ``what`` is unavailable for ``reason``.

    The message says that ``instead``, the reference the kernel is tested against,
    runs (the same results to round-off, slower; the robot's control loop is even
    equal to the bit) and that ``env_var=python`` chooses it and silences the
    warning.
    """
    if (what, reason) in _warned:
        return
    _warned.add((what, reason))
    warnings.warn(
        f"{what} is unavailable ({reason}); using {instead} (the reference it is tested "
        "against: the same results to round-off, slower). "
        f"Set {env_var}=python to choose it and silence this warning.",
        UserWarning,
        stacklevel=stacklevel + 1,
    )
