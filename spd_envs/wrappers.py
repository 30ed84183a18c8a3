"""Wrappers that adapt the SPD stiffness action to other action conventions.

- :class:`TangentAction`: a ``Box(-1, 1, (n,))`` action for RL libraries,
  mapped onto the SPD action space through the Exp map, every Box action
  giving a valid stiffness.
- :class:`SpectralAction`: a ``Box(-1, 1, (n,))`` action that covers the
  whole action space (log-eigenvalues between the bounds and a rotation).
- :class:`ProjectAction`: the opt-in remedy for actions outside the space:
  projects them (nearest valid stiffness in Frobenius norm) and reports how
  far they were.
"""

from __future__ import annotations

import math
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from numpy.typing import ArrayLike, NDArray

from spd_envs._validation import real_array
from spd_envs.geometry.kernels import apply, congruence, mandel_indices
from spd_envs.geometry.spd2 import congruence_scalar, expm_scalar
from spd_envs.manifold import check_spd
from spd_envs.spaces import SPDSpace

__all__ = ["TangentAction", "ProjectAction", "SpectralAction", "safe_tangent_scale"]

#: Round-off accepted beyond the Box, in ulps of 1: gymnasium's RescaleAction
#: maps the bounds of its own Box onto ``[-1, 1]`` with an error of an ulp or two.
_BOX_ULPS = 4
_BOX_LIMIT = 1.0 + _BOX_ULPS * np.finfo(float).eps


def _spd_action_space(env: gym.Env) -> SPDSpace:
    space = env.action_space
    if not isinstance(space, SPDSpace):
        raise ValueError(
            f"env must have an SPDSpace action space (spd_envs/MassSpringDamper-v0); "
            f"found {space!r}"
        )
    return space


def safe_tangent_scale(base: ArrayLike, min_eig: float, max_eig: float) -> float:
    """Largest scale ``s`` for which every ``a`` in ``[-1, 1]^n`` maps into the bounds.

    With :math:`W = \\mathrm{mat}(s a)` (Mandel), Gershgorin's theorem bounds
    :math:`\\|W\\|_2 \\le s (1 + (m - 1)/\\sqrt 2)` (the diagonal entries are at
    most ``s``, the off-diagonal ones :math:`s / \\sqrt 2`; the bound is reached
    at a corner of the box), and the eigenvalues of
    :math:`B^{1/2} \\exp(W) B^{1/2}` lie in
    :math:`[\\lambda_{min}(B) e^{-\\|W\\|_2}, \\lambda_{max}(B) e^{\\|W\\|_2}]`, so

    .. math:: s = \\frac{\\min(\\log(\\lambda_{min}(B) / \\lambda_{lo}),\\
              \\log(\\lambda_{hi} / \\lambda_{max}(B)))}{1 + (m - 1) / \\sqrt 2}.

    Raises
    ------
    ValueError
        If ``base`` is not SPD with eigenvalues strictly inside the bounds.
    """
    b = check_spd(base, "base")
    if b.ndim != 2:
        raise ValueError(f"base must be one (m, m) matrix; found shape {b.shape}")
    w = np.linalg.eigvalsh(b)
    if w[0] <= min_eig or w[-1] >= max_eig:
        raise ValueError(
            f"base must have eigenvalues strictly inside ({min_eig:g}, {max_eig:g}); "
            f"found [{w[0]:.6g}, {w[-1]:.6g}] (the geometric mean of the bounds times the "
            "identity is the default)"
        )
    m = b.shape[0]
    return min(math.log(w[0] / min_eig), math.log(max_eig / w[-1])) / (1.0 + (m - 1) / math.sqrt(2))


class TangentAction(
    gym.ActionWrapper[Any, NDArray[np.float64], NDArray[np.float64]],
    gym.utils.RecordConstructorArgs,
):
    """``Box(-1, 1, (n,))`` actions mapped to stiffness by the Exp map at a base.

    .. math:: K(a) = \\mathrm{Exp}_B\\big(B^{1/2} \\mathrm{mat}(s a) B^{1/2}\\big)
              = B^{1/2} \\exp\\big(\\mathrm{mat}(s a)\\big) B^{1/2}

    ``a`` holds the Mandel coordinates (diagonal first, then :math:`\\sqrt 2`
    times each superdiagonal) of the tangent vector at ``B`` whitened by
    :math:`B^{-1/2}`, so that the Box is a ball of the affine-invariant metric
    around ``B`` (for ``B = c I`` this is plain Mandel coordinates divided by
    ``c``). The scale ``s`` (:func:`safe_tangent_scale`) makes every Box
    action a valid stiffness; with the default base, the geometric mean of
    the bounds times the identity, the corners of the Box reach the bounds.
    This is the action PPO or SAC can emit. Actions outside the Box raise a
    ``ValueError`` (RL libraries clip to the Box before stepping), except for
    a round-off of up to 4 ulps (``|a| <= 1 + 4 eps``, what rescaling
    wrappers such as ``gymnasium.wrappers.RescaleAction`` produce), which is
    taken as the Box boundary.

    Parameters
    ----------
    env : gymnasium.Env
        An environment with an :class:`~spd_envs.SPDSpace` action space.
    base : array_like, shape (m, m), optional
        Base stiffness ``B``, eigenvalues strictly inside the bounds;
        :math:`\\sqrt{\\lambda_{lo} \\lambda_{hi}}\\, I` by default.
    scale : float, optional
        ``s``, at most the safe scale (the default).

    Notes
    -----
    The Box is a ball around ``B``, not the whole space: with the default
    bounds (10 and 1000 N/m) and base (100 N/m times the identity), an
    isotropic stiffness is limited to [26, 385] N/m, and the reach depends on
    the orientation (the largest eigenvalue is 385 N/m for an ellipse aligned
    with the axes, the 1000 N/m bound only at 45 degrees, at a corner of the
    Box). :class:`SpectralAction` covers the whole space.
    """

    def __init__(
        self, env: gym.Env, base: ArrayLike | None = None, scale: float | None = None
    ) -> None:
        gym.utils.RecordConstructorArgs.__init__(self, base=base, scale=scale)
        gym.ActionWrapper.__init__(self, env)
        spd = _spd_action_space(env)
        m = spd.m
        if base is None:
            base = math.sqrt(spd.min_eig * spd.max_eig) * np.eye(m)
        if spd.min_eig == spd.max_eig:
            raise ValueError(
                "the action space has min_eig == max_eig: a single stiffness, nothing to "
                "parametrize"
            )
        self.base = np.array(check_spd(base, "base"), dtype=np.float64)
        safe = safe_tangent_scale(self.base, spd.min_eig, spd.max_eig)
        if scale is None:
            scale = safe
        elif not np.isscalar(scale) or not np.isfinite(scale) or scale <= 0:
            raise ValueError(f"scale must be a finite number > 0; found {scale!r}")
        elif scale > safe * (1.0 + 1e-12):
            raise ValueError(
                f"scale must be at most {safe:.6g} so that every Box action is a valid "
                f"stiffness for this base; found {scale!r}"
            )
        self.scale = float(scale)
        self._root, self._inv_root = (
            apply(self.base, np.sqrt),
            apply(self.base, lambda w: 1.0 / np.sqrt(w)),
        )
        self._root_rows = self._root.tolist()
        self._row, self._col, self._weight = mandel_indices(m)
        self._m = m
        self.action_space = spaces.Box(-1.0, 1.0, (spd.n,), dtype=np.float64)

    def action(self, action: ArrayLike) -> NDArray[np.float64]:
        """The stiffness :math:`K(a)` of a Box action ``a``.

        Raises
        ------
        ValueError
            If ``a`` has the wrong shape, is not finite or leaves ``[-1, 1]``.
        """
        a = real_array(action, "action", finite=False, copy=False)
        n = self.action_space.shape[0]
        if a.shape != (n,):
            raise ValueError(f"action must have shape ({n},); found shape {a.shape}")
        values = a.tolist()
        if not all(map(math.isfinite, values)):
            raise ValueError(f"action must be finite; found {values!r}")
        largest = max(map(abs, values))
        if largest > _BOX_LIMIT:
            raise ValueError(
                f"action must lie in [-1, 1] (up to {_BOX_ULPS} ulps of round-off); found "
                f"max |a| = {largest!r} (clip it to the Box, as RL libraries do)"
            )
        if largest > 1.0:
            # round-off of a rescaling wrapper: the Box corner it was meant to be
            values = [min(1.0, max(-1.0, v)) for v in values]
            a = np.array(values)
        if self._m == 2:
            return self._action2(values)
        w = np.empty((self._m, self._m))
        scaled = self.scale * a / self._weight
        w[self._row, self._col] = scaled
        w[self._col, self._row] = scaled
        return congruence(self._root, apply(w, np.exp, positive=False))

    def _action2(self, values: list[float]) -> NDArray[np.float64]:
        """The 2x2 closed form of :meth:`action` on floats (:mod:`spd_envs.geometry.spd2`)."""
        s = self.scale
        e11, e12, e22 = expm_scalar(s * values[0], s * values[2] / math.sqrt(2.0), s * values[1])
        (p, q), (_, t) = self._root_rows
        k11, k12, k22 = congruence_scalar(p, q, t, e11, e12, e22)
        return np.array([[k11, k12], [k12, k22]])

    def reverse_action(self, action: ArrayLike) -> NDArray[np.float64]:
        """The Box coordinates of a stiffness (they may leave ``[-1, 1]``).

        .. math:: a = \\mathrm{vec}\\big(\\log(B^{-1/2} K B^{-1/2})\\big) / s
        """
        k = check_spd(action, "action")
        if k.shape != (self._m, self._m):
            raise ValueError(f"action must have shape ({self._m}, {self._m}); found {k.shape}")
        log_w = apply(congruence(self._inv_root, k), np.log)
        return log_w[self._row, self._col] * self._weight / self.scale


class ProjectAction(gym.Wrapper, gym.utils.RecordConstructorArgs):
    """Project every action onto the SPD action space before stepping (opt-in).

    .. math:: P(X) = V \\,\\mathrm{clip}(\\Lambda, \\lambda_{lo}, \\lambda_{hi})\\, V^T,
              \\quad V \\Lambda V^T = (X + X^T) / 2

    the nearest valid stiffness in Frobenius norm
    (:meth:`spd_envs.SPDSpace.project`). ``info["action_projection"]`` gives
    :math:`\\|X - P(X)\\|_F` (0 for a valid action), so that clipping is never
    silent. Wrong shapes and NaN still raise a ``ValueError``.
    """

    def __init__(self, env: gym.Env) -> None:
        gym.utils.RecordConstructorArgs.__init__(self)
        gym.Wrapper.__init__(self, env)
        self._spd = _spd_action_space(env)

    def step(self, action: ArrayLike) -> tuple[Any, float, bool, bool, dict[str, Any]]:
        """Step with the projected action; report the projection distance in ``info``."""
        projected = self._spd.project(action)
        action = real_array(action, "action", finite=False, copy=False)
        distance = float(np.linalg.norm(action - projected))
        obs, reward, terminated, truncated, info = self.env.step(projected)
        info = dict(info)
        info["action_projection"] = distance
        return obs, reward, terminated, truncated, info


class SpectralAction(
    gym.ActionWrapper[Any, NDArray[Any], NDArray[np.float64]],
    gym.utils.RecordConstructorArgs,
):
    """``Box(-1, 1, (n,))`` actions that cover the whole SPD action space.

    The first ``m`` coordinates are the log-eigenvalues scaled between the
    bounds, the last ``m (m - 1) / 2`` the generator of the eigenvector
    rotation:

    .. math:: K(a) = R\\, \\mathrm{diag}(\\lambda)\\, R^T,\\quad
              \\log \\lambda_i = c + \\rho\\, a_i,\\quad
              R = \\exp(\\pi\\, \\Omega(a_{m+1:})),

    with :math:`c = (\\log \\lambda_{lo} + \\log \\lambda_{hi}) / 2`,
    :math:`\\rho = (\\log \\lambda_{hi} - \\log \\lambda_{lo}) / 2` and
    :math:`\\Omega` the skew-symmetric matrix whose strict upper triangle
    holds the coordinates (superdiagonal by superdiagonal, the Mandel order).
    For ``m = 2``, :math:`R` is the rotation by :math:`\\pi a_3`.

    Every Box action is a valid stiffness (eigenvalues exactly in the bounds,
    up to round-off), and every stiffness of the space has Box coordinates
    (:meth:`reverse_action`): a rotation has a principal logarithm with
    angles in :math:`[-\\pi, \\pi]`, whose entries are bounded by its spectral
    norm. The map is many-to-one (eigenvalue order, rotations by multiples of
    the symmetry of the ellipsoid), and :meth:`reverse_action` picks the
    preimage with ascending eigenvalues. Actions outside the Box raise a
    ``ValueError`` (RL libraries clip to the Box before stepping).

    Parameters
    ----------
    env : gymnasium.Env
        An environment with an :class:`~spd_envs.SPDSpace` action space.
    dtype : numpy dtype
        Of the Box: ``np.float64`` (default) or ``np.float32`` for RL libraries.
    """

    def __init__(self, env: gym.Env, dtype: Any = np.float64) -> None:
        gym.utils.RecordConstructorArgs.__init__(self, dtype=dtype)
        gym.ActionWrapper.__init__(self, env)
        spd = _spd_action_space(env)
        if np.dtype(dtype) not in (np.dtype(np.float64), np.dtype(np.float32)):
            raise ValueError(f"dtype must be np.float64 or np.float32; found {dtype!r}")
        self._m = m = spd.m
        self._spd = spd
        self._centre = 0.5 * (math.log(spd.min_eig) + math.log(spd.max_eig))
        self._radius = 0.5 * (math.log(spd.max_eig) - math.log(spd.min_eig))
        row, col, _ = mandel_indices(m)
        self._upper = (row[m:], col[m:])
        self.action_space = spaces.Box(-1.0, 1.0, (spd.n,), dtype=np.dtype(dtype).type)

    def _check_box(self, action: ArrayLike) -> NDArray[np.float64]:
        a = real_array(action, "action", finite=False, copy=False)
        n = self.action_space.shape[0]
        if a.shape != (n,):
            raise ValueError(f"action must have shape ({n},); found shape {a.shape}")
        if not np.all(np.isfinite(a)):
            raise ValueError(f"action must be finite; found {a.tolist()!r}")
        largest = float(np.max(np.abs(a)))
        if largest > _BOX_LIMIT:
            raise ValueError(
                f"action must lie in [-1, 1] (up to {_BOX_ULPS} ulps of round-off); found "
                f"max |a| = {largest!r} (clip it to the Box, as RL libraries do)"
            )
        # round-off of a rescaling wrapper: the Box corner it was meant to be
        return np.clip(a, -1.0, 1.0) if largest > 1.0 else a

    def action(self, action: ArrayLike) -> NDArray[np.float64]:
        """The stiffness :math:`K(a)` of a Box action ``a``.

        Raises
        ------
        ValueError
            If ``a`` has the wrong shape, is not finite or leaves ``[-1, 1]``.
        """
        a = self._check_box(action)
        m = self._m
        lo, hi = self._spd.min_eig, self._spd.max_eig
        # exp(c +- rho) may miss the bound by an ulp
        lam = np.clip(np.exp(self._centre + self._radius * a[:m]), lo, hi)
        if m == 2:
            theta = math.pi * float(a[2])
            c, s = math.cos(theta), math.sin(theta)
            l1, l2 = float(lam[0]), float(lam[1])
            k11 = l1 * c * c + l2 * s * s
            k22 = l1 * s * s + l2 * c * c
            k12 = (l1 - l2) * c * s
            return np.array([[k11, k12], [k12, k22]])
        omega = np.zeros((m, m))
        omega[self._upper] = math.pi * a[m:]
        omega -= omega.T
        rot = _rotation_exp(omega)
        k = (rot * lam) @ rot.T
        return 0.5 * (k + k.T)

    def reverse_action(self, action: ArrayLike) -> NDArray[np.float64]:
        """The Box coordinates of a stiffness of the space (ascending eigenvalues).

        .. math:: a_i = (\\log \\lambda_i - c) / \\rho, \\quad
                  a_{m+1:} = \\mathrm{upper}(\\log R) / \\pi

        with :math:`R` the eigenvectors as a rotation (``det R = 1``).
        Eigenvalues at a bound may leave ``[-1, 1]`` by round-off; they are
        returned as computed. Raises a ``ValueError`` for a matrix outside the
        space.
        """
        m = self._m
        _, w, v = self._spd.eig(action, "action")
        u = (np.log(w) - self._centre) / self._radius
        if m == 2:
            # eigenvector of the first eigenvalue (c, s) = (cos theta, sin theta)
            theta = math.atan2(float(v[1, 0]), float(v[0, 0]))
            if theta > 0.5 * math.pi:
                theta -= math.pi
            elif theta <= -0.5 * math.pi:
                theta += math.pi
            return np.array([u[0], u[1], theta / math.pi])
        if np.linalg.det(v) < 0:
            v = v.copy()
            v[:, 0] = -v[:, 0]
        omega = _rotation_log(v)
        return np.concatenate([u, omega[self._upper] / math.pi])


def _rotation_exp(omega: NDArray[np.float64]) -> NDArray[np.float64]:
    """Rotation ``exp(omega)`` of a skew-symmetric matrix (Rodrigues' formula for m = 3)."""
    if omega.shape[0] == 3:
        from scipy.spatial.transform import Rotation

        rotvec = np.array([omega[2, 1], omega[0, 2], omega[1, 0]])
        return Rotation.from_rotvec(rotvec).as_matrix()
    from scipy.linalg import expm

    return expm(omega)


def _rotation_log(rot: NDArray[np.float64]) -> NDArray[np.float64]:
    """Principal logarithm of a rotation (angles in ``[-pi, pi]``), skew-symmetric."""
    if rot.shape[0] == 3:
        from scipy.spatial.transform import Rotation

        w1, w2, w3 = Rotation.from_matrix(rot).as_rotvec()
        return np.array([[0.0, -w3, w2], [w3, 0.0, -w1], [-w2, w1, 0.0]])
    from scipy.linalg import logm

    omega = np.real(logm(rot))
    return 0.5 * (omega - omega.T)
