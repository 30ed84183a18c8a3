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

from spd_envs._validation import positive_float
from spd_envs.geometry.kernels import apply, congruence, sqrt_invsqrt
from spd_envs.mass_spring_damper.env import MassSpringDamperEnv

__all__ = ["EnergyTank"]

#: Spacing of floats just below 1: the finest bisection step on ``s`` in [0, 1].
_EPS = float(np.finfo(float).eps)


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
        A :class:`~spd_envs.MassSpringDamperEnv`, or a Panda task of
        :mod:`spd_envs.robot` (possibly wrapped by wrappers that keep its action
        a stiffness matrix). On the arm, :math:`e = x - x_d` is the deflection
        of the Cartesian spring and the refill :math:`D_k` is the energy the
        controller's Cartesian damper dissipated over the step,
        :math:`\\sum \\dot{\\tilde x}^T D(q) \\dot{\\tilde x}\\, \\delta t` over its control steps.
    capacity : float
        Tank capacity in J, > 0.
    initial_level : float, optional
        Level at reset, in ``[0, capacity]``; ``capacity`` by default.
    tolerance : float
        Bisection tolerance on ``s``, in ``[2.2e-16, 1]`` (the spacing of
        floats near 1 is the finest step the bisection can take).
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
        if not isinstance(env.unwrapped, MassSpringDamperEnv) and not hasattr(
            env.unwrapped, "spring_displacement"
        ):
            raise ValueError(
                "env must wrap a MassSpringDamperEnv or an environment with a Cartesian "
                "spring (spring_displacement and info['damper_dissipation'], as the Panda "
                f"tasks of spd_envs.robot); found {type(env.unwrapped).__name__}"
            )
        capacity = positive_float(capacity, "capacity", remedy="the tank capacity in J")
        level = capacity if initial_level is None else positive_float(
            initial_level, "initial_level", allow_zero=True, maximum=capacity,
            remedy=f"a level in J in [0, capacity = {capacity:g}]")
        tolerance = positive_float(tolerance, "tolerance", maximum=1.0)
        if tolerance < _EPS:
            raise ValueError(
                f"tolerance must be >= {_EPS:.3g}, the spacing of floats near s = 1, which "
                f"the bisection on s in [0, 1] cannot get below; found {tolerance!r}"
            )
        self.capacity = capacity
        self.initial_level = level
        self.tolerance = tolerance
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
        if not isinstance(base, MassSpringDamperEnv):
            return self._step_spring(base, action)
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

    def _step_spring(self, base: Any, action: ArrayLike) -> tuple[Any, float, bool, bool, dict]:
        """The tank on an arm's Cartesian spring: the switch costs
        :math:`\\tfrac12 e^T (K' - K) e` with :math:`e = x - x_d`; the controller's
        Cartesian damper refills it by what it dissipated over the step."""
        new = base.action_space.check(action)
        previous = base.stiffness
        e = base.spring_displacement
        requested = 0.0 if previous is None else 0.5 * float(e @ (new - previous) @ e)
        scale, applied, injected = 1.0, new, requested
        if requested > self.level:
            scale, applied = self._scale_back(previous, new, e)
            injected = 0.5 * float(e @ (applied - previous) @ e)
        obs, reward, terminated, truncated, info = self.env.step(applied)
        refill = max(float(info["damper_dissipation"]), 0.0)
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
            if not lo < mid < hi:
                break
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

