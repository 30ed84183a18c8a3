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

Building, caching and the selection are :mod:`spd_envs.native`'s (the cache in
``$SPD_ENVS_CACHE_DIR``, else ``$XDG_CACHE_HOME/spd-dmp``, else
``~/.cache/spd-dmp``, keyed by the source, the MuJoCo version, the platform and
the compiler command); this module adds MuJoCo's headers and library, the
struct's layout and LAPACK's ``dsyevd``.
"""

from __future__ import annotations

import ctypes
from collections.abc import Callable
from importlib import resources
from pathlib import Path
from typing import Any

from spd_envs import native
from spd_envs.native import CACHE_DIR_ENV, cache_dir

__all__ = [
    "CACHE_DIR_ENV",
    "CONTROL_LOOP_ENV",
    "CompiledLoopUnavailable",
    "LoopContext",
    "cache_dir",
    "dsyevd_pointer",
    "lapack_pointer",
    "load_mujoco_kernel",
    "load",
    "resolve_control_loop",
    "warn_fallback",
]

#: Environment variable selecting the control loop: ``auto``, ``python`` or ``c``.
CONTROL_LOOP_ENV = "SPD_ENVS_CONTROL_LOOP"
CHOICES = native.CHOICES
SOURCE = "compiled_loop.c"
#: The C source's ``SPD_LOOP_ABI``: the layout of :class:`LoopContext`.
ABI = 4
FLAGS = native.DEFAULT_FLAGS


class CompiledLoopUnavailable(native.NativeUnavailable):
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
    return native.resolve_choice(value, argument="control_loop", env_var=CONTROL_LOOP_ENV)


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


def load() -> ctypes.CDLL:
    """The compiled loop's library, built into the cache first if needed.

    Raises
    ------
    CompiledLoopUnavailable
        With the reason: not POSIX, no compiler, no MuJoCo headers or library,
        a compile or load failure, or a library of another layout.
    """
    return load_mujoco_kernel("compiled_loop", _configure)


def load_mujoco_kernel(name: str, configure: Callable[[ctypes.CDLL, Path], None]) -> ctypes.CDLL:
    """The kernel ``<name>.c`` of this package (:func:`spd_envs.native.load_library`),
    compiled against the headers and the library of the installed ``mujoco`` wheel
    (its version in the cache key); errors are :class:`CompiledLoopUnavailable`."""
    mujoco, include, library = _mujoco_paths()
    return native.load_library(
        name,
        resources.files("spd_envs.robot").joinpath(f"{name}.c").read_bytes(),
        flags=(*FLAGS, f"-I{include}"),
        link=(str(library), f"-Wl,-rpath,{library.parent}", "-lm"),
        key=(mujoco.__version__,),
        configure=configure,
        error=CompiledLoopUnavailable,
    )


def _configure(lib: ctypes.CDLL, target: Path) -> None:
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


def dsyevd_pointer() -> int:
    """Address of LAPACK's ``dsyevd`` as SciPy exports it (``scipy.linalg.cython_lapack``):
    the routine ``scipy.linalg.lapack.dsyevd`` calls, so both loops decompose alike."""
    return lapack_pointer("dsyevd")


def lapack_pointer(routine: str) -> int:
    """Address of the LAPACK ``routine`` (e.g. ``"dsygv"``) of :mod:`scipy.linalg.cython_lapack`,
    the one :mod:`scipy.linalg.lapack` calls: a kernel calling it computes as numpy's path."""
    from scipy.linalg import cython_lapack

    capsule = cython_lapack.__pyx_capi__[routine]
    name = ctypes.pythonapi.PyCapsule_GetName
    name.restype, name.argtypes = ctypes.c_char_p, [ctypes.py_object]
    pointer = ctypes.pythonapi.PyCapsule_GetPointer
    pointer.restype, pointer.argtypes = ctypes.c_void_p, [ctypes.py_object, ctypes.c_char_p]
    return int(pointer(capsule, name(capsule)))


def warn_fallback(reason: str) -> None:
    """The warning of ``auto`` falling back to the Python loop (once per reason and process)."""
    native.warn_fallback("spd_envs.robot: the compiled control loop", reason,
                         env_var=CONTROL_LOOP_ENV, instead="the Python loop", stacklevel=4)
