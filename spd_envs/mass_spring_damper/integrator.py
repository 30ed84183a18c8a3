"""The exact zero-order-hold integration of the mass-spring-damper, in one place.

The stiffness and the external force are held over each control step, and
each step is integrated exactly: in the eigenbasis of the stiffness the modes
decouple into damped oscillators under a constant input, whose transition
coefficients are computed here three ways that agree to the last bit:

- :func:`mode_coefficients`, one mode in plain floats (the scalar environment:
  numpy on 2-vectors costs more than the arithmetic);
- :func:`zoh_modal_coefficients`, the same over an array of modes, a loop over
  :func:`mode_coefficients` (the reference the tests compare against);
- :func:`batched_mode_coefficients` and :func:`ratio_coefficients`, the same
  formulas on arrays (the vector environment), with the same roundings, so a
  vector environment reproduces N scalar ones bit for bit.

A full damping matrix does not decouple: :func:`expm_step` takes one augmented
matrix exponential instead.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike, NDArray

from spd_envs._validation import positive_float

__all__ = [
    "zoh_modal_coefficients",
    "batched_mode_coefficients",
    "mode_coefficients",
    "ratio_coefficients",
    "modal_step",
    "expm_step",
]


def mode_coefficients(
    omega2: float, a: float, h: float
) -> tuple[float, float, float, float, float, float]:
    """Scalar kernel of :func:`zoh_modal_coefficients` (plain floats: a step of
    the 2-DoF environment costs tens of microseconds, numpy on 2-vectors does not)."""
    q = a * a - omega2
    if q > 0.0:
        root_q = math.sqrt(q)
        x = root_q * h
        # e^{(sqrt q - a) h} with sqrt q - a = -omega^2 / (sqrt q + a): no cancellation.
        slow = math.exp(-h * omega2 / (root_q + a))
        ec = 0.5 * slow * (1.0 + math.exp(-2.0 * x))
        esh = slow * (-math.expm1(-2.0 * x) / (2.0 * x)) if x > 0.0 else slow
    else:
        x = math.sqrt(-q) * h
        decay_h = math.exp(-a * h)
        ec = decay_h * math.cos(x)
        esh = decay_h * (math.sin(x) / x if x > 0.0 else 1.0)
    s = h * esh
    phi11 = ec + a * s
    return phi11, s, -omega2 * s, ec - a * s, (1.0 - phi11) / omega2, s


def zoh_modal_coefficients(
    omega2: ArrayLike, decay: ArrayLike, dt: float
) -> tuple[NDArray[np.float64], ...]:
    """Exact one-step transition of damped oscillators under a constant input.

    Each mode obeys :math:`\\ddot e + 2 a \\dot e + \\omega^2 e = u` with
    :math:`u` held over the step :math:`h`. With :math:`q = a^2 - \\omega^2`,
    :math:`C = \\cosh(\\sqrt q h)` and :math:`S = \\sinh(\\sqrt q h) / \\sqrt q`
    (entire functions of ``q``: :math:`\\cos` and :math:`\\sin` when the mode
    is under-damped, ``C = 1``, ``S = h`` when critically damped),

    .. math::
        \\begin{bmatrix} e(h) \\\\ \\dot e(h) \\end{bmatrix} = e^{-a h}
        \\begin{bmatrix} C + a S & S \\\\ -\\omega^2 S & C - a S \\end{bmatrix}
        \\begin{bmatrix} e(0) \\\\ \\dot e(0) \\end{bmatrix} +
        \\begin{bmatrix} (1 - \\Phi_{11}) / \\omega^2 \\\\ e^{-a h} S \\end{bmatrix} u.

    The three regimes are one formula: the under-damped branch evaluates
    :math:`\\sin(x) / x` (exact at ``q = 0``, the critical case), the
    over-damped branch factors :math:`e^{(\\sqrt q - a) h}` with
    :math:`\\sqrt q - a = -\\omega^2 / (\\sqrt q + a)` (no cancellation for
    strongly over-damped modes, no overflow) and computes
    :math:`(1 - e^{-2x}) / 2x` with ``expm1``, so eigenvalues at or near
    critical damping lose no accuracy. The input gain
    :math:`(1 - \\Phi_{11}) / \\omega^2` has an absolute error of a few ulps of
    the static deflection :math:`u / \\omega^2`.

    Parameters
    ----------
    omega2 : array_like, shape (m,)
        Squared natural frequencies :math:`\\lambda_i / M`, > 0.
    decay : array_like, shape (m,)
        Decay rates :math:`a_i = d_i / (2 M)`, >= 0 (:math:`\\zeta_i \\omega_i`).
    dt : float
        Step :math:`h` in s.

    Returns
    -------
    phi11, phi12, phi21, phi22, gain_e, gain_v : ndarray, shape (m,)
        Transition entries and the gains of the held input ``u`` (force / mass).
    """
    omega2 = np.atleast_1d(np.asarray(omega2, dtype=np.float64))
    decay = np.broadcast_to(np.asarray(decay, dtype=np.float64), omega2.shape)
    if not np.all(np.isfinite(omega2)) or np.any(omega2 <= 0):
        raise ValueError(f"omega2 must be finite and > 0; found {omega2!r}")
    if not np.all(np.isfinite(decay)) or np.any(decay < 0):
        raise ValueError(f"decay must be finite and >= 0; found {decay!r}")
    h = positive_float(dt, "dt")
    rows = [mode_coefficients(float(w2), float(a), h) for w2, a in zip(omega2, decay)]
    return tuple(np.array(col) for col in zip(*rows))


def batched_mode_coefficients(
    omega2: NDArray[np.float64],
    a: NDArray[np.float64],
    h: float,
    out: tuple[NDArray[np.float64], ...] | None = None,
) -> tuple[NDArray[np.float64], ...]:
    """:func:`zoh_modal_coefficients` on arrays of modes.

    The same formulas, both branches evaluated where they apply (under-damped
    :math:`q = a^2 - \\omega^2 \\le 0`: :math:`e^{-ah}\\cos x`,
    :math:`e^{-ah} \\sin(x)/x`; over-damped: the factored slow exponential and
    ``expm1``), without division by zero on the branch not taken.

    Parameters
    ----------
    omega2, a : ndarray
        Squared natural frequencies and decay rates of the modes, same shape.
    h : float
        Step.
    out : tuple of six ndarray, optional
        Where to write the six coefficients (each of ``omega2``'s shape).

    Returns
    -------
    phi11, phi12, phi21, phi22, gain_e, gain_v : ndarray
    """
    q = a * a - omega2
    # |q| of a few ulps (critical damping, a = sqrt(omega2)): both branches agree
    # to round-off there, and the under-damped one needs no square root of q
    over = q > 1e-12 * omega2
    n_over = np.count_nonzero(over)
    if n_over == q.size:
        ec, esh = _overdamped(omega2, a, q, h)
    elif n_over == 0:
        ec, esh = _underdamped(a, q, h)
    else:
        ec = np.empty_like(q)
        esh = np.empty_like(q)
        ec[over], esh[over] = _overdamped(omega2[over], a[over], q[over], h)
        under = ~over
        ec[under], esh[under] = _underdamped(a[under], q[under], h)
    if out is None:
        out = tuple(np.empty_like(q) for _ in range(6))
    phi11, s, phi21, phi22, gain_e, gain_v = out
    np.multiply(h, esh, out=s)
    # the same roundings as ec + a s, -omega2 s, ec - a s, (1 - phi11) / omega2
    np.multiply(a, s, out=phi11)
    np.subtract(ec, phi11, out=phi22)
    np.add(ec, phi11, out=phi11)
    np.multiply(omega2, s, out=phi21)
    np.negative(phi21, out=phi21)
    np.subtract(1.0, phi11, out=gain_e)
    np.divide(gain_e, omega2, out=gain_e)
    gain_v[...] = s
    return out


def _overdamped(
    omega2: NDArray[np.float64], a: NDArray[np.float64], q: NDArray[np.float64], h: float
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """``e^{-ah} C`` and ``e^{-ah} S / h`` of over-damped modes (q > 0)."""
    root_q = np.sqrt(q)
    x = root_q * h
    slow = np.exp(-h * omega2 / (root_q + a))
    t = np.expm1(-2.0 * x)
    positive = x > 0.0
    if positive.all():
        ratio = -t / (2.0 * x)
    else:
        ratio = np.where(positive, -t / (2.0 * np.where(positive, x, 1.0)), 1.0)
    return 0.5 * slow * (2.0 + t), slow * ratio


def _underdamped(
    a: NDArray[np.float64], q: NDArray[np.float64], h: float
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """``e^{-ah} C`` and ``e^{-ah} S / h`` of under- or critically damped modes (q <= 0)."""
    x = np.sqrt(np.maximum(-q, 0.0)) * h
    decay = np.exp(-a * h)
    positive = x > 0.0
    if positive.all():
        return decay * np.cos(x), decay * (np.sin(x) / x)
    if not positive.any():
        # critically damped modes (the tied damping): cos 0 = sin(x)/x = 1
        return decay, decay
    ratio = np.where(positive, np.sin(x) / np.where(positive, x, 1.0), 1.0)
    return decay * np.cos(x), decay * ratio


def ratio_coefficients(
    omega2: NDArray[np.float64], zeta: float, h: float, modes: NDArray[np.float64]
) -> None:
    """:func:`batched_mode_coefficients` of modes damped at the ratio ``zeta``, into ``modes``.

    With :math:`a = \\zeta \\omega`, :math:`q = a^2 - \\omega^2 = (\\zeta^2 - 1)
    \\omega^2` has the sign of :math:`\\zeta - 1` for every mode, so the regime is
    decided once: :math:`x = \\omega h \\sqrt{1 - \\zeta^2}` (under-damped),
    :math:`q = 0` exactly at :math:`\\zeta = 1` (:math:`C = 1`, :math:`S = h`), and
    :math:`\\sqrt q = \\omega \\sqrt{\\zeta^2 - 1}`,
    :math:`e^{(\\sqrt q - a) h} = e^{-\\omega h / (\\sqrt{\\zeta^2 - 1} + \\zeta)}`
    (over-damped). ``modes[j, o, i]`` (shape ``(2, 2, 3, N)``) receives the
    coefficient of input ``i`` (deflection, velocity, force / mass) in output ``o``
    (deflection, velocity) of mode ``j``: ``[[p11, p12, gain_e], [p21, p22, gain_v]]``.
    """
    omega = np.sqrt(omega2)
    a = omega if zeta == 1.0 else zeta * omega
    p11, p12, gain_e = modes[:, 0, 0], modes[:, 0, 1], modes[:, 0, 2]
    p21, p22, gain_v = modes[:, 1, 0], modes[:, 1, 1], modes[:, 1, 2]
    if zeta == 1.0:
        ec = esh = np.exp(a * -h)
    elif zeta < 1.0:
        decay = np.exp(a * -h)
        x = omega * (h * math.sqrt(1.0 - zeta * zeta))
        ec = decay * np.cos(x)
        esh = decay * (np.sin(x) / x)
    else:
        root = math.sqrt(zeta * zeta - 1.0)
        x = omega * (h * root)
        slow = np.exp(omega * (-h / (root + zeta)))
        t = np.expm1(-2.0 * x)
        ec = 0.5 * slow * (2.0 + t)
        esh = slow * (-t / (2.0 * x))
    # the roundings of batched_mode_coefficients: ec ± a s, -omega2 s, (1 - phi11) / omega2
    np.multiply(h, esh, out=p12)
    np.multiply(a, p12, out=p11)
    np.subtract(ec, p11, out=p22)
    np.add(ec, p11, out=p11)
    np.multiply(omega2, p12, out=p21)
    np.negative(p21, out=p21)
    np.subtract(1.0, p11, out=gain_e)
    np.divide(gain_e, omega2, out=gain_e)
    np.copyto(gain_v, p12)


def modal_step(
    w: list[float],
    vecs: list[list[float]],
    e: list[float],
    v: list[float],
    f: list[float],
    mass: float,
    dt: float,
    zeta: float,
    d_scalar: float | None,
) -> tuple[list[float], list[float]]:
    """ZOH step in the eigenbasis ``vecs`` (eigenvectors as rows) of the stiffness."""
    m = len(e)
    e_new = [0.0] * m
    v_new = [0.0] * m
    for lam, u in zip(w, vecs):
        omega2 = lam / mass
        a = zeta * math.sqrt(omega2) if d_scalar is None else 0.5 * d_scalar / mass
        p11, p12, p21, p22, ge, gv = mode_coefficients(omega2, a, dt)
        em = vm = um = 0.0
        for i in range(m):
            em += u[i] * e[i]
            vm += u[i] * v[i]
            um += u[i] * f[i]
        um /= mass
        en = p11 * em + p12 * vm + ge * um
        vn = p21 * em + p22 * vm + gv * um
        for i in range(m):
            e_new[i] += u[i] * en
            v_new[i] += u[i] * vn
    return e_new, v_new


def expm_step(
    stiffness: NDArray[np.float64],
    damping: NDArray[np.float64],
    mass: float,
    dt: float,
    e: NDArray[np.float64],
    v: NDArray[np.float64],
    f: NDArray[np.float64],
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Exact ZOH step of a general linear system by one augmented matrix exponential.

    :math:`\\exp\\big(h [[A, B], [0, 0]]\\big) = [[\\Phi, \\Gamma], [0, I]]` with
    :math:`A = [[0, I], [-K/M, -D/M]]`, :math:`B = [[0], [I/M]]` (Van Loan 1978).
    """
    from scipy.linalg import expm

    m = e.size
    z = np.zeros((3 * m, 3 * m))
    z[:m, m : 2 * m] = np.eye(m)
    z[m : 2 * m, :m] = -stiffness / mass
    z[m : 2 * m, m : 2 * m] = -damping / mass
    z[m : 2 * m, 2 * m :] = np.eye(m) / mass
    big = expm(dt * z)
    state = big[: 2 * m, : 2 * m] @ np.concatenate([e, v]) + big[: 2 * m, 2 * m :] @ f
    return state[:m], state[m:]
