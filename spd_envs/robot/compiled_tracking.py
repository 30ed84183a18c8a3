"""Manipulability tracking's compiled step: the C kernel and its context.

``compiled_tracking.c`` (package data beside this module) runs the control step of
:func:`spd_envs.robot.manipulability.track` for the translation ellipsoid with
damped inverses: the ellipsoid and :math:`J_m`, the logarithm (LAPACK ``dsygv``
from :mod:`scipy.linalg.cython_lapack`), the damped least-squares and null-space
solves, the joint-limit check; with a :class:`~spd_envs.robot.kinematics.PandaModel`'s
``tip_kinematics`` whole runs of steps in one call, MuJoCo's kinematics included.
A step it does not take (a joint about to cross its limit, a singular Gram matrix,
a logarithm LAPACK refuses) is left to the general numpy step, which stays the
reference. It is built and cached like the environments' compiled control loop,
and selected by the same switch (``track``'s ``control_loop=``, else
``SPD_ENVS_CONTROL_LOOP``: ``auto``, ``python`` or ``c``).
"""

from __future__ import annotations

import ctypes
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from spd_envs.robot import compiled_loop
from spd_envs.robot.compiled_loop import CompiledLoopUnavailable

__all__ = ["MAX_JOINTS", "TrackingContext", "Tracker", "load", "unsupported"]

SOURCE = "compiled_tracking.c"
#: The C source's ``SPD_TRACK_ABI``: the layout of :class:`TrackingContext`.
ABI = 1
#: ``SPD_TRACK_MAX_JOINTS``: the largest arm the kernel's stack arrays hold.
MAX_JOINTS = 32
_MODES = {"main": 0, "secondary": 1, "posture": 2}


class TrackingContext(ctypes.Structure):
    """The C struct ``spd_track`` of ``compiled_tracking.c``."""

    _fields_ = [
        ("m", ctypes.c_void_p),
        ("d", ctypes.c_void_p),
        ("site", ctypes.c_int),
        ("n", ctypes.c_int),
        ("n_steps", ctypes.c_int),
        ("mode", ctypes.c_int),
        ("geometric", ctypes.c_int),
        ("task_priority", ctypes.c_int),
        ("gain", ctypes.c_double),
        ("position_gain", ctypes.c_double),
        ("posture_gain", ctypes.c_double),
        ("damping2", ctypes.c_double),
        ("position_damping2", ctypes.c_double),
        ("dt", ctypes.c_double),
        ("ww", ctypes.c_void_p),
        ("rest", ctypes.c_void_p),
        ("lower", ctypes.c_void_p),
        ("upper", ctypes.c_void_p),
        ("desired", ctypes.c_void_p),
        ("desired_stride", ctypes.c_int),
        ("target", ctypes.c_void_p),
        ("target_stride", ctypes.c_int),
        ("velocity", ctypes.c_void_p),
        ("velocity_stride", ctypes.c_int),
        ("qs", ctypes.c_void_p),
        ("xs", ctypes.c_void_p),
        ("ms", ctypes.c_void_p),
        ("jac", ctypes.c_void_p),
        ("qdot", ctypes.c_void_p),
        ("next", ctypes.c_void_p),
        ("dsygv", ctypes.c_void_p),
    ]


def unsupported(controller: Any, n: int) -> str | None:
    """Why the compiled step cannot run ``controller`` on ``n`` joints, or None if it can."""
    if not controller._translation:
        return f"it tracks the translation ellipsoid only, not task={controller.task!r}"
    if controller._tip_index != slice(0, 3):
        return f"its tip task is the translation, not tip_task={controller.tip_task!r}"
    if controller.damping <= 0 or controller.position_damping <= 0:
        return ("it solves with damped inverses only (damping and position_damping > 0); "
                "the pseudo-inverse of lambda = 0 is the Python loop's")
    if n > MAX_JOINTS:
        return f"it holds arms of at most {MAX_JOINTS} joints; found {n}"
    if controller._ww is not None and controller._ww.shape != (n,):
        return f"the controller's weights are for {controller._ww.size} joints, not {n}"
    if controller.mode == "posture" and np.shape(controller.rest_posture) != (n,):
        return f"the rest posture is for {np.size(controller.rest_posture)} joints, not {n}"
    return None


def _per_step(values: NDArray[np.float64] | None, size: int) -> tuple[NDArray | None, int]:
    """A contiguous copy and its stride per step (0 for a value held constant)."""
    if values is None:
        return None, 0
    if values.strides[0] == 0:
        return np.ascontiguousarray(values[0], dtype=np.float64).reshape(size), 0
    return np.ascontiguousarray(values, dtype=np.float64).reshape(-1, size), size


class Tracker:
    """The context of one :func:`~spd_envs.robot.manipulability.track` run in C.

    Holds the arrays the context points to (``qs``, ``xs`` and ``ms`` are the run's
    outputs, written in place) for as long as the run lasts.
    """

    def __init__(self, lib: ctypes.CDLL, controller: Any, qs: NDArray, xs: NDArray,
                 ms: NDArray, dt: float, desired: NDArray | None, target: NDArray | None,
                 velocity: NDArray | None, model: Any = None, data: Any = None,
                 site: int = -1) -> None:
        n_steps, n = qs.shape
        self.n = n
        self.jac = np.zeros((6, n))
        self.qdot = np.zeros(n)
        self.next = np.zeros(n)
        desired_c, desired_stride = _per_step(desired, 9)
        target_c, target_stride = _per_step(target, 3)
        velocity_c, velocity_stride = _per_step(velocity, 3)
        ww = None if controller._ww is None else np.ascontiguousarray(controller._ww)
        rest, lower, upper = (None if value is None
                              else np.ascontiguousarray(value, dtype=np.float64)
                              for value in (controller.rest_posture, controller.lower,
                                            controller.upper))
        self._keep = [qs, xs, ms, desired_c, target_c, velocity_c, ww, rest, lower, upper]
        ctx = TrackingContext()
        if model is not None:
            ctx.m, ctx.d, ctx.site = model._address, data._address, int(site)
            self.jacp = np.zeros((3, model.nv))
            self.jacr = np.zeros((3, model.nv))
        ctx.n, ctx.n_steps = n, n_steps
        ctx.mode = _MODES[controller.mode]
        ctx.geometric = int(controller.error == "geometric")
        ctx.task_priority = int(controller.nullspace == "task-priority")
        ctx.gain = controller.gain
        ctx.position_gain = controller.position_gain
        ctx.posture_gain = controller.posture_gain
        ctx.damping2 = controller.damping * controller.damping
        ctx.position_damping2 = controller.position_damping * controller.position_damping
        ctx.dt = dt
        for name, arr in (("ww", ww), ("rest", rest), ("lower", lower),
                          ("upper", upper), ("desired", desired_c),
                          ("target", target_c), ("velocity", velocity_c), ("qs", qs),
                          ("xs", xs), ("ms", ms), ("jac", self.jac), ("qdot", self.qdot),
                          ("next", self.next)):
            if arr is not None:
                if not (arr.dtype == np.float64 and arr.flags.c_contiguous):  # the outputs
                    raise TypeError(f"{name} must be a contiguous float64 array; found "
                                    f"{arr.dtype}, contiguous: {arr.flags.c_contiguous}")
                setattr(ctx, name, arr.ctypes.data)
        ctx.desired_stride = desired_stride
        ctx.target_stride = target_stride
        ctx.velocity_stride = velocity_stride
        ctx.dsygv = lib.dsygv_address
        self.ctx = ctx
        self._pointer = ctypes.pointer(ctx)
        self._step = lib.spd_track_step
        self._run = lib.spd_track_run

    def step(self, k: int) -> bool:
        """Step ``k`` from ``qs[k]``, ``xs[k]`` and :attr:`jac`: True if taken (``ms[k]``,
        :attr:`qdot` and :attr:`next` written), False if the general step must take it."""
        return not self._step(self._pointer, k)

    def run(self, start: int) -> int:
        """Steps from ``start`` with MuJoCo's kinematics; the first one not taken, or n_steps."""
        return self._run(self._pointer, start, self.jacp.ctypes.data, self.jacr.ctypes.data)


def load() -> ctypes.CDLL:
    """The kernel's library, built into the cache of :mod:`spd_envs.native` first if needed
    (:func:`~spd_envs.robot.compiled_loop.load_mujoco_kernel`).

    Raises
    ------
    CompiledLoopUnavailable
        With the reason, as :func:`spd_envs.robot.compiled_loop.load`.
    """
    return compiled_loop.load_mujoco_kernel("compiled_tracking", _configure)


def _configure(lib: ctypes.CDLL, target: Path) -> None:
    """Check the library's layout, declare its functions, find LAPACK's ``dsygv``."""
    lib.spd_track_abi.restype = ctypes.c_int
    lib.spd_track_size.restype = ctypes.c_int
    if lib.spd_track_abi() != ABI or lib.spd_track_size() != ctypes.sizeof(TrackingContext):
        raise CompiledLoopUnavailable(
            f"{target} has layout {lib.spd_track_abi()} of {lib.spd_track_size()} bytes; "
            f"expected {ABI} of {ctypes.sizeof(TrackingContext)} (delete it to rebuild)"
        )
    lib.spd_track_step.restype = ctypes.c_int
    lib.spd_track_step.argtypes = [ctypes.POINTER(TrackingContext), ctypes.c_int]
    lib.spd_track_run.restype = ctypes.c_int
    lib.spd_track_run.argtypes = [ctypes.POINTER(TrackingContext), ctypes.c_int,
                                  ctypes.c_void_p, ctypes.c_void_p]
    try:
        lib.dsygv_address = compiled_loop.lapack_pointer("dsygv")
    except (ImportError, KeyError, AttributeError, OSError) as exc:
        raise CompiledLoopUnavailable(
            f"SciPy's LAPACK dsygv is not reachable from C here ({type(exc).__name__}: {exc})"
        ) from exc

