"""Energy-tank passivity for stiffness changes (Ferraguti et al., 2013 style).

Changing the stiffness ``K`` of a spring that is deflected by ``e`` changes its
stored energy by :math:`\\tfrac12 e^T (K_{new} - K) e` without any work at the
port: a variable stiffness can inject energy and break passivity. The
:class:`EnergyTank` wrapper books that energy against a tank that only
damping refills, and scales back a change the tank cannot pay for, so that the
energy injected by stiffness changes never exceeds the initial tank level plus
the energy the damper has dissipated.

Reference: C. Ferraguti, C. Secchi and C. Fantuzzi, "A tank-based approach to
impedance control with variable stiffness", ICRA 2013.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
from numpy.typing import ArrayLike, NDArray

from spd_envs.geometry.kernels import apply, congruence, sqrt_invsqrt
from spd_envs.mass_spring_damper.env import MassSpringDamperEnv

__all__ = ["EnergyTank"]


class EnergyTank(gym.Wrapper, gym.utils.RecordConstructorArgs):
    """Stiffness changes drawn from an energy tank refilled by damping.

    With :math:`e` the displacement from the rest position at the switch and
    :math:`K` the stiffness held over the last step, a new stiffness
    :math:`K'` costs :math:`\\Delta E = \\tfrac12 e^T (K' - K) e` (negative:
    energy returned to the tank). If :math:`\\Delta E` exceeds the level
    :math:`T`, the change is scaled back along the affine-invariant geodesic,

    .. math:: K(s) = K^{1/2} (K^{-1/2} K' K^{-1/2})^{s} K^{1/2}, \\qquad
              s^* = \\max\\{s \\in [0, 1] : \\Delta E(s) \\le T\\},

    which stays SPD and inside the eigenvalue bounds (the geodesic between
    two matrices of the space stays in it); :math:`\\Delta E(s)` is a sum of
    exponentials in ``s`` with positive weights, convex, so ``s*`` is found by
    bisection. After the step the damper's dissipation over it, exact for the
    held stiffness and force,

    .. math:: D_k = E_k - E_{k+1} + f^T (e_{k+1} - e_k), \\qquad
              E = \\tfrac12 M \\|v\\|^2 + \\tfrac12 e^T K e,

    refills the tank, up to its capacity (energy beyond it is dissipated for
    good, as in Ferraguti et al.). Hence, over any episode,
    :math:`\\sum_k \\Delta E_k \\le T_0 + \\sum_k D_k`.

    ``info`` gains ``tank_level`` (J, after the step), ``tank_scale``
    (``s*``, 1 when the change was paid in full), ``tank_requested``
    (:math:`\\Delta E` of the requested change), ``tank_injected``
    (:math:`\\Delta E` of the applied one) and ``tank_refill`` (:math:`D_k`
    credited). The first step of an episode has no previous stiffness: it
    injects nothing (the spring starts with it, as in
    ``info["energy_injected"]``).

    Parameters
    ----------
    env : gymnasium.Env
        A :class:`~spd_envs.MassSpringDamperEnv` (possibly wrapped by
        wrappers that keep its action a stiffness matrix).
    capacity : float
        Tank capacity in J, > 0.
    initial_level : float, optional
        Level at reset, in ``[0, capacity]``; ``capacity`` by default.
    tolerance : float
        Bisection tolerance on ``s``.
    """

    def __init__(
        self,
        env: gym.Env,
        capacity: float = 1.0,
        initial_level: float | None = None,
        tolerance: float = 1e-10,
    ) -> None:
        gym.utils.RecordConstructorArgs.__init__(
            self, capacity=capacity, initial_level=initial_level, tolerance=tolerance
        )
        gym.Wrapper.__init__(self, env)
        if not isinstance(env.unwrapped, MassSpringDamperEnv):
            raise ValueError(
                f"env must wrap a MassSpringDamperEnv; found {type(env.unwrapped).__name__}"
            )
        if not np.isscalar(capacity) or not np.isfinite(capacity) or capacity <= 0:
            raise ValueError(f"capacity must be a finite number > 0 (J); found {capacity!r}")
        level = capacity if initial_level is None else initial_level
        if not np.isscalar(level) or not np.isfinite(level) or not 0 <= level <= capacity:
            raise ValueError(
                f"initial_level must be a number in [0, capacity = {capacity:g}]; "
                f"found {initial_level!r}"
            )
        if not np.isscalar(tolerance) or not 0 < tolerance < 1:
            raise ValueError(f"tolerance must be a number in (0, 1); found {tolerance!r}")
        self.capacity = float(capacity)
        self.initial_level = float(level)
        self.tolerance = float(tolerance)
        self.level = self.initial_level

    def reset(self, **kwargs: Any) -> tuple[Any, dict[str, Any]]:
        """Reset the environment and refill the tank to ``initial_level``."""
        obs, info = self.env.reset(**kwargs)
        self.level = self.initial_level
        info = dict(info)
        info["tank_level"] = self.level
        return obs, info

    def step(self, action: ArrayLike) -> tuple[Any, float, bool, bool, dict[str, Any]]:
        """Pay the stiffness change from the tank (scaled back if needed), then refill it."""
        base: MassSpringDamperEnv = self.env.unwrapped
        new = base.action_space.check(action)
        previous = base.stiffness
        e = base.position - base.rest_position
        v = base.velocity
        requested = 0.0 if previous is None else 0.5 * float(e @ (new - previous) @ e)
        scale, applied, injected = 1.0, new, requested
        if requested > self.level:
            scale, applied = self._scale_back(previous, new, e)
            injected = 0.5 * float(e @ (applied - previous) @ e)
        f = base._forces[base._step]
        energy_before = 0.5 * base.mass * float(v @ v) + 0.5 * float(e @ applied @ e)
        obs, reward, terminated, truncated, info = self.env.step(applied)
        e_next = base.position - base.rest_position
        v_next = base.velocity
        energy_after = 0.5 * base.mass * float(v_next @ v_next) + 0.5 * float(
            e_next @ applied @ e_next
        )
        dissipated = energy_before - energy_after + float(f @ (e_next - e))
        refill = max(dissipated, 0.0)
        # injected <= level, so the level stays >= 0 in floating point too
        self.level = min(self.capacity, self.level - injected + refill)
        info = dict(info)
        info.update(
            tank_level=self.level,
            tank_scale=scale,
            tank_requested=requested,
            tank_injected=injected,
            tank_refill=refill,
        )
        return obs, reward, terminated, truncated, info

    def _scale_back(
        self, previous: NDArray[np.float64], new: NDArray[np.float64], e: NDArray[np.float64]
    ) -> tuple[float, NDArray[np.float64]]:
        """Largest ``s`` whose geodesic point injects at most the tank level."""
        root, inv_root = sqrt_invsqrt(previous, "stiffness")
        mu, vec = np.linalg.eigh(congruence(inv_root, new))
        coef = (vec.T @ (root @ e)) ** 2
        base_energy = 0.5 * float(coef.sum())
        log_mu = np.log(mu)

        def injected(s: float) -> float:
            return 0.5 * float(coef @ np.exp(s * log_mu)) - base_energy

        lo, hi = 0.0, 1.0
        while hi - lo > self.tolerance:
            mid = 0.5 * (lo + hi)
            if injected(mid) <= self.level:
                lo = mid
            else:
                hi = mid
        space = self.env.unwrapped.action_space
        whitened = congruence(inv_root, new)
        # round-off of the matrix power must neither overdraw nor leave the bounds:
        # step back along the geodesic until it does neither
        for _ in range(20):
            point = congruence(root, apply(whitened, lambda w, s=lo: w**s))
            point = 0.5 * (point + point.T)
            if 0.5 * float(e @ (point - previous) @ e) <= self.level and space.contains(point):
                return lo, point
            lo = max(0.0, lo - max(self.tolerance, 1e-3 * lo))
        return 0.0, previous.copy()

    @property
    def spent_fraction(self) -> float:
        """``1 - level / capacity``."""
        return 1.0 - self.level / self.capacity

