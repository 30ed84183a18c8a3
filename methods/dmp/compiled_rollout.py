"""SPD-DMP's 2x2 rollout compiled: build, load, select and call.

``compiled_rollout.c`` (package data beside this module) is the scalar loop of
:func:`methods.dmp.numerics._rollout2` and the batch of
:func:`methods.dmp.numerics._rollout2_batched` in C, the same operations in the
same order; :mod:`spd_envs.native` compiles it on first use with the system's C
compiler (``-O2 -ffp-contract=off``), caches it per user and loads it with
:mod:`ctypes`. :func:`methods.dmp.numerics.rollout` and
:func:`~methods.dmp.numerics.single_step` call it for 2x2 states.

Selection (``kernel=`` of :meth:`methods.SPDDMP.reproduce`,
:meth:`~methods.SPDDMP.reset` and of the numerics, else the environment
variable ``SPD_DMP_KERNEL``): ``"auto"`` (the default) the compiled kernel where
it builds and loads, else the Python path (the reason in
:func:`fallback_reason` and one :class:`UserWarning`); ``"python"`` the Python
and numpy path, the reference the tests compare with; ``"c"`` the compiled
kernel or :class:`CompiledRolloutUnavailable` naming the reason.

Agreement with the Python path: the operations are the same, but libm's
``hypot`` (which numpy uses too) is not Python's :func:`math.hypot`, so a
compiled rollout differs from the Python loop's by a few units in the last
place that the integration carries along (measured: below 1e-13 relative on
the paper's demonstration; tested to 1e-12), and the batched form agrees with
numpy's batch to the bit where numpy's functions are libm's.
"""

from __future__ import annotations

import ctypes
import threading
from importlib import resources

import numpy as np
from numpy.typing import NDArray

from spd_envs import native

__all__ = [
    "KERNEL_ENV",
    "CompiledRolloutUnavailable",
    "fallback_reason",
    "library",
    "load",
    "resolve_kernel",
    "rollout2",
    "rollout2_batch",
]

#: Environment variable selecting SPD-DMP's 2x2 rollout: ``auto``, ``python`` or ``c``.
KERNEL_ENV = "SPD_DMP_KERNEL"
SOURCE = "compiled_rollout.c"
#: The C source's ``SPD_ROLLOUT2_ABI``: the functions' signatures.
ABI = 2

_DOUBLE = ctypes.c_double
_PTR = ctypes.c_void_p
_LONG = ctypes.c_long


class CompiledRolloutUnavailable(native.NativeUnavailable):
    """The compiled 2x2 rollout cannot be built or loaded here (the message says why)."""


def resolve_kernel(value: str | None) -> str:
    """The kernel asked for: ``value``, else ``$SPD_DMP_KERNEL``, else ``"auto"``."""
    return native.resolve_choice(value, argument="kernel", env_var=KERNEL_ENV)


def _configure(lib: ctypes.CDLL, target: object) -> None:
    lib.spd_rollout2_abi.restype = ctypes.c_int
    if lib.spd_rollout2_abi() != ABI:
        raise CompiledRolloutUnavailable(
            f"{target} has signatures {lib.spd_rollout2_abi()}; expected {ABI} "
            "(delete it to rebuild)"
        )
    lib.spd_rollout2.restype = ctypes.c_int
    lib.spd_rollout2.argtypes = [ctypes.c_int, _PTR, _PTR, _LONG, _PTR, _PTR, _DOUBLE, _DOUBLE,
                                 _PTR, _PTR, _PTR]
    lib.spd_rollout2_batch.restype = None
    lib.spd_rollout2_batch.argtypes = [ctypes.c_int, ctypes.c_int, _PTR, _PTR, _LONG, _LONG,
                                       _PTR, _LONG, _LONG, _PTR, _DOUBLE, _DOUBLE, _PTR, _PTR]


def load() -> ctypes.CDLL:
    """The compiled rollout's library, built into the cache first if needed.

    Raises
    ------
    CompiledRolloutUnavailable
        With the reason: not POSIX, no compiler, an unwritable cache, a
        compile or load failure.
    """
    return native.load_library(
        "compiled_rollout",
        resources.files("methods.dmp").joinpath(SOURCE).read_bytes(),
        configure=_configure,
        error=CompiledRolloutUnavailable,
    )


_lock = threading.Lock()
#: the outcome of the first load in this process: the library, or why it failed
_loaded: dict[str, ctypes.CDLL | CompiledRolloutUnavailable] = {}


def library(kernel: str | None = None) -> ctypes.CDLL | None:
    """The compiled kernel for ``kernel`` (see the module's docstring), or ``None``.

    ``None`` for ``"python"``, and for ``"auto"`` where the kernel is unavailable
    (after one warning per reason and process); the first load's outcome is kept
    for the process.

    Raises
    ------
    ValueError
        If ``kernel`` (or ``$SPD_DMP_KERNEL``) is not ``auto``, ``python`` or ``c``.
    CompiledRolloutUnavailable
        For ``"c"`` where the kernel is unavailable.
    """
    choice = resolve_kernel(kernel)
    if choice == "python":
        return None
    found = _loaded.get("lib")
    if found is None:
        with _lock:
            found = _loaded.get("lib")  # another thread may have loaded it meanwhile
            if found is None:
                try:
                    found = load()
                except CompiledRolloutUnavailable as exc:
                    found = exc
                _loaded["lib"] = found
    if isinstance(found, ctypes.CDLL):
        return found
    if choice == "c":
        raise CompiledRolloutUnavailable(f"kernel='c' was asked for, but {found}") from None
    native.warn_fallback("methods.dmp: the compiled 2x2 rollout", str(found),
                         env_var=KERNEL_ENV, stacklevel=5)
    return None


def fallback_reason() -> str | None:
    """Why ``"auto"`` runs the Python path in this process (None: it does not, or not yet)."""
    found = _loaded.get("lib")
    return str(found) if isinstance(found, CompiledRolloutUnavailable) else None


def _address(a: NDArray[np.float64]) -> int:
    return a.__array_interface__["data"][0]


def rollout2(
    lib: ctypes.CDLL,
    y0: NDArray[np.float64],
    goals: NDArray[np.float64],
    forcing: NDArray[np.float64],
    s: NDArray[np.float64],
    alpha_z: float,
    beta_z: float,
    z0: NDArray[np.float64],
    root: NDArray[np.float64] | None = None,
) -> tuple[NDArray[np.float64], NDArray[np.float64]] | None:
    """:func:`methods.dmp.numerics._rollout2` compiled, from and to 2x2 matrices.

    The conversions to Pauli coordinates (:func:`spd_envs.geometry.spd2.pauli`)
    and back (:func:`~spd_envs.geometry.spd2.from_pauli`, then the congruence by
    ``root`` of :func:`methods.dmp.numerics.from_frame`) run in C too, with the
    same arithmetic.

    Parameters
    ----------
    y0 : ndarray, shape (2, 2)
        Start in the base frame.
    goals : ndarray, shape (K or 1, 2, 2)
        Goals in the base frame.
    forcing : ndarray, shape (K, 3)
        Forcing terms in Pauli coordinates.
    s : ndarray, shape (K,)
    alpha_z, beta_z : float
    z0 : ndarray, shape (3,)
        Start scaled velocity in Pauli coordinates.
    root : ndarray, shape (2, 2), optional
        Map the states back from the base frame by it.

    Returns
    -------
    (y, z) : ndarray, shapes (K + 1, 2, 2) and (3,) (Pauli coordinates), or None
        where the Python loop raises (a step out of the domain of its functions).
    """
    k = s.shape[0]
    y0, goals, forcing, s = (np.ascontiguousarray(a, dtype=np.float64)
                             for a in (y0, goals, forcing, s))
    z = np.array(z0, dtype=np.float64)
    out = np.empty((k + 1, 2, 2))
    # the contiguous copy must outlive the call: a temporary's address would dangle
    root = None if root is None else np.ascontiguousarray(root, dtype=np.float64)
    root_address = None if root is None else _address(root)
    failed = lib.spd_rollout2(k, _address(y0), _address(goals), 4 if goals.shape[0] == k else 0,
                              _address(forcing), _address(s), alpha_z, alpha_z * beta_z,
                              _address(z), root_address, _address(out))
    return None if failed else (out, z)


def _strides(a: NDArray[np.float64], rows: int) -> tuple[int, int]:
    """Strides in doubles of a (steps, batch, 3) array (0 along a broadcast axis)."""
    step, rollout = (st // 8 for st in a.strides[:2])
    return (step if a.shape[0] == rows else 0), rollout


def rollout2_batch(
    lib: ctypes.CDLL,
    y0: NDArray[np.float64],
    goals: NDArray[np.float64],
    forcing: NDArray[np.float64],
    s: NDArray[np.float64],
    alpha_z: float,
    beta_z: float,
    z0: NDArray[np.float64],
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """:func:`methods.dmp.numerics._rollout2_batched` compiled: the same arguments (Pauli
    coordinates; a forcing term for the batch or one per rollout) and results."""
    b, k = y0.shape[0], s.shape[0]
    y0 = np.ascontiguousarray(y0, dtype=np.float64)
    s = np.ascontiguousarray(s, dtype=np.float64)
    z = np.array(z0, dtype=np.float64, order="C")
    if forcing.ndim == 2:
        forcing = forcing[:, None, :]
    arrays = []
    for a in (goals, forcing):
        a = np.asarray(a, dtype=np.float64)
        if a.strides[-1] != 8 or any(st % 8 for st in a.strides) or not a.flags.aligned:
            a = np.ascontiguousarray(a)
        arrays.append(a)
    goals, forcing = arrays
    g_step, g_rollout = _strides(goals, k)
    f_step, f_rollout = _strides(forcing, k)
    if goals.shape[1] == 1:
        g_rollout = 0
    if forcing.shape[1] == 1:
        f_rollout = 0
    out = np.empty((b, k + 1, 3))
    lib.spd_rollout2_batch(b, k, _address(y0), _address(goals), g_step, g_rollout,
                           _address(forcing), f_step, f_rollout, _address(s), alpha_z,
                           alpha_z * beta_z, _address(z), _address(out))
    return out, z
