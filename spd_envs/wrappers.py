"""Wrappers that adapt the SPD stiffness action to other action conventions.

- :class:`TangentAction`: a ``Box(-1, 1, (n,))`` action for RL libraries,
  mapped onto the SPD action space through the Exp map, every Box action
  giving a valid stiffness.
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

from spd_envs._spd2 import congruence_scalar, expm_scalar
from spd_envs.manifold import _apply, _congruence, _mandel_indices, _real_array, check_spd
from spd_envs.spaces import SPDSpace

__all__ = ["TangentAction", "ProjectAction", "safe_tangent_scale"]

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
            _apply(self.base, np.sqrt),
            _apply(self.base, lambda w: 1.0 / np.sqrt(w)),
        )
        self._root_rows = self._root.tolist()
        self._row, self._col, self._weight = _mandel_indices(m)
        self._m = m
        self.action_space = spaces.Box(-1.0, 1.0, (spd.n,), dtype=np.float64)

    def action(self, action: ArrayLike) -> NDArray[np.float64]:
        """The stiffness :math:`K(a)` of a Box action ``a``.

        Raises
        ------
        ValueError
            If ``a`` has the wrong shape, is not finite or leaves ``[-1, 1]``.
        """
        a = _real_array(action, "action")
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
        return _congruence(self._root, _apply(w, np.exp, positive=False))

    def _action2(self, values: list[float]) -> NDArray[np.float64]:
        """The 2x2 closed form of :meth:`action` on floats (:mod:`spd_envs._spd2`)."""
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
        log_w = _apply(_congruence(self._inv_root, k), np.log)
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
        distance = float(np.linalg.norm(_real_array(action, "action") - projected))
        obs, reward, terminated, truncated, info = self.env.step(projected)
        info = dict(info)
        info["action_projection"] = distance
        return obs, reward, terminated, truncated, info
