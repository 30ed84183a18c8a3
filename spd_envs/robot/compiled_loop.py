"""The Panda environments' compiled control loop: build, cache and load.

``compiled_loop.c`` (package data beside this module) runs the control steps of
one policy step in one call: ``mj_step1``, the impedance controller's model
update every ``update_every`` steps (LAPACK's ``dsyevd`` taken from
:mod:`scipy.linalg.cython_lapack`), its state and torque, the policy step's
logs, the torque saturation, ``mj_step2``, the contact wrench and its filter,
the damper's power, MuJoCo's reset of a bad state. It is
compiled on first use with the system's C compiler against the headers and the
library of the installed ``mujoco`` wheel, and cached per user; the environments
load it with :mod:`ctypes` (:func:`load`).

Selection (the environments' ``control_loop=`` argument, else the environment
variable ``SPD_ENVS_CONTROL_LOOP``): ``"auto"`` (the default) uses the compiled
loop when it builds and loads, else the Python loop (the reason in the
environment's ``control_loop_fallback`` and one :class:`UserWarning`);
``"python"`` the Python loop; ``"c"`` the compiled loop or a
:class:`CompiledLoopUnavailable` error naming the reason.

The cache: ``$SPD_ENVS_CACHE_DIR``, else ``$XDG_CACHE_HOME/spd-dmp``, else
``~/.cache/spd-dmp``; one shared library per hash of the source, the MuJoCo
version, the platform and the compiler command, written to a temporary file
and renamed into place (parallel workers never see half a file), the compile
itself under a file lock so that they do not all compile it.
"""

from __future__ import annotations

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
from importlib import resources
from pathlib import Path
from typing import Any

__all__ = [
    "CONTROL_LOOP_ENV",
    "CompiledLoopUnavailable",
    "LoopContext",
    "cache_dir",
    "dsyevd_pointer",
    "load",
    "resolve_control_loop",
    "warn_fallback",
]

#: Environment variable selecting the control loop: ``auto``, ``python`` or ``c``.
CONTROL_LOOP_ENV = "SPD_ENVS_CONTROL_LOOP"
#: Environment variable naming the cache directory of the compiled loop.
CACHE_DIR_ENV = "SPD_ENVS_CACHE_DIR"
CHOICES = ("auto", "python", "c")
SOURCE = "compiled_loop.c"
#: The C source's ``SPD_LOOP_ABI``: the layout of :class:`LoopContext`.
ABI = 4
# no -ffast-math, and no fused multiply-adds: the loop must round as numpy does
FLAGS = ("-O2", "-std=c99", "-shared", "-fPIC", "-ffp-contract=off")


class CompiledLoopUnavailable(RuntimeError):
    """The compiled control loop cannot be built or loaded here (the message says why)."""


class LoopContext(ctypes.Structure):
    """The C struct ``spd_loop`` of ``compiled_loop.c``: sizes and array pointers."""

    _fields_ = [
        ("m", ctypes.c_void_p),
        ("d", ctypes.c_void_p),
        ("nv", ctypes.c_int),
        ("narm", ctypes.c_int),
        ("nz", ctypes.c_int),
        ("site", ctypes.c_int),
        ("body", ctypes.c_int),
        ("sensor_adr", ctypes.c_int),
        ("sensor_width", ctypes.c_int),
        ("filter_n", ctypes.c_int),
        ("dt", ctypes.c_double),
        ("gains", ctypes.c_void_p),
        ("state", ctypes.c_void_p),
        ("q_des", ctypes.c_void_p),
        ("q_null", ctypes.c_void_p),
        ("tau", ctypes.c_void_p),
        ("jac", ctypes.c_void_p),
        ("damping", ctypes.c_void_p),
        ("torque_limit", ctypes.c_void_p),
        ("ref_x", ctypes.c_void_p),
        ("ref_v", ctypes.c_void_p),
        ("states", ctypes.c_void_p),
        ("torques", ctypes.c_void_p),
        ("sensor_log", ctypes.c_void_p),
        ("filtered", ctypes.c_void_p),
        ("raw", ctypes.c_void_p),
        ("buffer_sum", ctypes.c_void_p),
        ("inverse_counts", ctypes.c_void_p),
        ("jminv", ctypes.c_void_p),
        ("inverse_inertia", ctypes.c_void_p),
        ("ct_a", ctypes.c_void_p),
        ("t", ctypes.c_void_p),
        ("c", ctypes.c_void_p),
        ("ct", ctypes.c_void_p),
        ("k6", ctypes.c_void_p),
        ("pt", ctypes.c_void_p),
        ("kappa", ctypes.c_void_p),
        ("modal", ctypes.c_void_p),
        ("inertia", ctypes.c_void_p),
        ("damping_jac", ctypes.c_void_p),
        ("inertia_jac", ctypes.c_void_p),
        ("projected", ctypes.c_void_p),
        ("jminv_arm", ctypes.c_void_p),
        ("joint_terms", ctypes.c_void_p),
        ("damping_ratio", ctypes.c_double),
        ("nullspace_stiffness", ctypes.c_double),
        ("nullspace_damping", ctypes.c_double),
        ("posture", ctypes.c_int),
        ("dsyevd", ctypes.c_void_p),
    ]


def resolve_control_loop(value: str | None) -> str:
    """The control loop asked for: ``value``, else ``$SPD_ENVS_CONTROL_LOOP``, else ``auto``."""
    source = "control_loop"
    if value is None:
        value = os.environ.get(CONTROL_LOOP_ENV) or "auto"
        source = f"the environment variable {CONTROL_LOOP_ENV}"
    if not isinstance(value, str) or value.lower() not in CHOICES:
        raise ValueError(
            f"{source} must be one of {', '.join(map(repr, CHOICES))}; found {value!r}"
        )
    return value.lower()


def cache_dir() -> Path:
    """Directory of the compiled loop's cache (see the module's docstring)."""
    if os.environ.get(CACHE_DIR_ENV):
        return Path(os.environ[CACHE_DIR_ENV])
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return Path(base) / "spd-dmp"


def _compiler() -> list[str]:
    if os.environ.get("CC"):
        command = shlex.split(os.environ["CC"])
        if command and shutil.which(command[0]):
            return command
        raise CompiledLoopUnavailable(
            f"the C compiler named by $CC ({os.environ['CC']!r}) was not found"
        )
    for name in ("cc", "gcc", "clang"):
        path = shutil.which(name)
        if path:
            return [path]
    raise CompiledLoopUnavailable("no C compiler found (looked for $CC, cc, gcc and clang)")


def _mujoco_paths() -> tuple[Any, Path, Path]:
    import mujoco

    root = Path(mujoco.__file__).parent
    include = root / "include"
    if not (include / "mujoco" / "mujoco.h").is_file():
        raise CompiledLoopUnavailable(f"the mujoco wheel at {root} has no include/mujoco/mujoco.h")
    libraries = sorted(root.glob("libmujoco.so*")) + sorted(root.glob("libmujoco*.dylib"))
    if not libraries:
        raise CompiledLoopUnavailable(f"the mujoco wheel at {root} has no libmujoco library")
    return mujoco, include, libraries[0]


def _build(path: Path, source: bytes, command: list[str]) -> None:
    """Compile ``source`` with ``command`` to ``path``: a temporary file, then a rename."""
    path.parent.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(dir=path.parent, prefix=".build-") as tmp:
        src = Path(tmp) / SOURCE
        src.write_bytes(source)
        out = Path(tmp) / path.name
        try:
            names = {"{source}": str(src), "{output}": str(out)}
            done = subprocess.run(
                [names.get(arg, arg) for arg in command], capture_output=True, text=True,
                timeout=120,
            )
        except (OSError, subprocess.TimeoutExpired) as exc:
            raise CompiledLoopUnavailable(f"the C compiler {command[0]!r} failed: {exc}") from exc
        if done.returncode != 0 or not out.is_file():
            tail = (done.stderr or done.stdout).strip()[-800:]
            raise CompiledLoopUnavailable(
                f"compiling {SOURCE} failed (exit status {done.returncode}): {tail}"
            )
        os.replace(out, path)


def _locked(lock_path: Path) -> Any:
    """An exclusive lock on ``lock_path`` (a no-op where ``fcntl`` is missing)."""
    try:
        import fcntl
    except ImportError:  # pragma: no cover - not POSIX
        import contextlib

        return contextlib.nullcontext()

    class _Lock:
        def __enter__(self) -> None:
            self._file = open(lock_path, "a")
            fcntl.flock(self._file, fcntl.LOCK_EX)

        def __exit__(self, *exc: object) -> None:
            fcntl.flock(self._file, fcntl.LOCK_UN)
            self._file.close()

    return _Lock()


_loaded: dict[tuple[str, ...], ctypes.CDLL | CompiledLoopUnavailable] = {}
_lock = threading.Lock()


def load() -> ctypes.CDLL:
    """The compiled loop's library, built into the cache first if needed.

    Raises
    ------
    CompiledLoopUnavailable
        With the reason: not POSIX, no compiler, no MuJoCo headers or library,
        a compile or load failure, or a library of another layout.
    """
    if os.name != "posix":
        raise CompiledLoopUnavailable(
            f"the compiled loop is built on POSIX systems only, not {os.name!r}"
        )
    mujoco, include, library = _mujoco_paths()
    # the library after the source: linkers resolve symbols left to right
    command = [*_compiler(), *FLAGS, f"-I{include}", "{source}", "-o", "{output}",
               str(library), f"-Wl,-rpath,{library.parent}", "-lm"]
    source = resources.files("spd_envs.robot").joinpath(SOURCE).read_bytes()
    key = hashlib.sha256(
        b"\0".join([
            source, mujoco.__version__.encode(), sysconfig.get_platform().encode(),
            sys.implementation.name.encode(), " ".join(command).encode(),
        ])
    ).hexdigest()[:20]
    target = cache_dir() / f"compiled_loop-{key}{'.dylib' if sys.platform == 'darwin' else '.so'}"
    memo = (str(target),)
    with _lock:
        found = _loaded.get(memo)
        if found is None:
            try:
                found = _open(target, source, command)
            except CompiledLoopUnavailable as exc:
                found = exc
            _loaded[memo] = found
    if isinstance(found, CompiledLoopUnavailable):
        raise found
    return found


def _open(target: Path, source: bytes, command: list[str]) -> ctypes.CDLL:
    if not target.is_file():
        try:
            target.parent.mkdir(parents=True, exist_ok=True)
            with _locked(target.parent / ".compiled_loop.lock"):
                if not target.is_file():  # another worker may have built it meanwhile
                    _build(target, source, command)
        except OSError as exc:
            raise CompiledLoopUnavailable(
                f"the cache directory {target.parent} is not writable ({exc}); "
                f"set {CACHE_DIR_ENV} to a writable directory"
            ) from exc
    try:
        lib = ctypes.CDLL(str(target))
    except OSError as exc:
        raise CompiledLoopUnavailable(f"loading {target} failed: {exc}") from exc
    lib.spd_loop_abi.restype = ctypes.c_int
    lib.spd_loop_size.restype = ctypes.c_int
    if lib.spd_loop_abi() != ABI or lib.spd_loop_size() != ctypes.sizeof(LoopContext):
        raise CompiledLoopUnavailable(
            f"{target} has layout {lib.spd_loop_abi()} of {lib.spd_loop_size()} bytes; "
            f"expected {ABI} of {ctypes.sizeof(LoopContext)} (delete it to rebuild)"
        )
    step = lib.spd_policy_step
    step.restype = ctypes.c_int
    step.argtypes = [
        ctypes.POINTER(LoopContext), ctypes.c_int, ctypes.c_int, ctypes.c_int,
        ctypes.POINTER(ctypes.c_double), ctypes.POINTER(ctypes.c_int),
        ctypes.POINTER(ctypes.c_int), ctypes.POINTER(ctypes.c_int),
    ]
    try:
        lib.dsyevd_address = dsyevd_pointer()
    except (ImportError, KeyError, AttributeError, OSError) as exc:
        raise CompiledLoopUnavailable(
            f"SciPy's LAPACK dsyevd is not reachable from C here ({type(exc).__name__}: {exc})"
        ) from exc
    return lib


def dsyevd_pointer() -> int:
    """Address of LAPACK's ``dsyevd`` as SciPy exports it (``scipy.linalg.cython_lapack``):
    the routine ``scipy.linalg.lapack.dsyevd`` calls, so both loops decompose alike."""
    from scipy.linalg import cython_lapack

    capsule = cython_lapack.__pyx_capi__["dsyevd"]
    name = ctypes.pythonapi.PyCapsule_GetName
    name.restype, name.argtypes = ctypes.c_char_p, [ctypes.py_object]
    pointer = ctypes.pythonapi.PyCapsule_GetPointer
    pointer.restype, pointer.argtypes = ctypes.c_void_p, [ctypes.py_object, ctypes.c_char_p]
    return int(pointer(capsule, name(capsule)))


_warned: set[str] = set()


def warn_fallback(reason: str) -> None:
    """The warning of ``auto`` falling back to the Python loop (once per reason and process)."""
    if reason in _warned:
        return
    _warned.add(reason)
    warnings.warn(
        f"spd_envs.robot: the compiled control loop is unavailable ({reason}); using the "
        f"Python loop (same results, slower). Set {CONTROL_LOOP_ENV}=python to choose it "
        "and silence this warning.",
        UserWarning,
        stacklevel=3,
    )
