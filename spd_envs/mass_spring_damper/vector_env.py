"""A natively vectorized mass-spring-damper: N masses stepped by one numpy call.

``gym.make_vec("spd_envs/MassSpringDamper-v0", num_envs=N,
vectorization_mode="vector_entry_point")`` builds a
:class:`MassSpringDamperVectorEnv`; it gives the dynamics, rewards, infos and
autoreset of ``vectorization_mode="sync"`` (N copies of
:class:`~spd_envs.MassSpringDamperEnv` in a
:class:`~gymnasium.vector.SyncVectorEnv`), without a Python loop over the
environments in :meth:`~MassSpringDamperVectorEnv.step`.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from gymnasium.utils import seeding
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space
from numpy.typing import ArrayLike, NDArray

from spd_envs._validation import real_array
from spd_envs.mass_spring_damper.env import MassSpringDamperEnv
from spd_envs.mass_spring_damper.integrator import (
    batched_mode_coefficients,
    expm_step,
    ratio_coefficients,
)
from spd_envs.spaces import EIG_RTOL, SYMMETRY_RTOL

__all__ = ["MassSpringDamperVectorEnv", "batched_eigh"]


def batched_eigh(k: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Eigenvalues (ascending) and eigenvectors (columns) of a batch of symmetric matrices.

    For 2x2 the closed form of :meth:`spd_envs.SPDSpace.eig_lists`:
    :math:`\\lambda = (a + d)/2 \\mp \\sqrt{((a - d)/2)^2 + b^2}`, the major axis
    at :math:`\\theta = \\tfrac12 \\operatorname{atan2}(b, (a - d)/2)`; ``eigh``
    otherwise.

    Parameters
    ----------
    k : ndarray, shape (N, m, m)

    Returns
    -------
    w : ndarray, shape (N, m)
    v : ndarray, shape (N, m, m)
    """
    if k.shape[-1] != 2:
        return np.linalg.eigh(0.5 * (k + np.swapaxes(k, -1, -2)))
    a, d = k[:, 0, 0], k[:, 1, 1]
    b = 0.5 * (k[:, 0, 1] + k[:, 1, 0])
    half = 0.5 * (a - d)
    mean = 0.5 * (a + d)
    r = np.hypot(half, b)
    theta = 0.5 * np.arctan2(b, half)
    c, s = np.cos(theta), np.sin(theta)
    w = np.stack([mean - r, mean + r], axis=-1)
    v = np.empty(k.shape)
    v[:, 0, 0], v[:, 1, 0] = -s, c
    v[:, 0, 1], v[:, 1, 1] = c, s
    return w, v


def _log_from_eig(w: NDArray[np.float64], v: NDArray[np.float64]) -> NDArray[np.float64]:
    """``V diag(log w) V^T`` of a batch, ``w`` (N, m), ``v`` (N, m, m)."""
    return np.einsum("bij,bj,bkj->bik", v, np.log(w), v)


def _quad(k: NDArray[np.float64], e: NDArray[np.float64]) -> NDArray[np.float64]:
    """``e^T K e`` for a batch, ``k`` (N, m, m), ``e`` (N, m)."""
    return np.einsum("bi,bij,bj->b", e, k, e)


#: Rows ``((a - d) / 2, (a + d) / 2, (b + c) / 2, b - c)`` of ``[[a, b], [c, d]]``
#: flattened: one product gives the 2x2 closed form's inputs and the asymmetry.
_HALF_MEAN_B = np.array(
    [[0.5, 0.0, 0.0, -0.5], [0.5, 0.0, 0.0, 0.5], [0.0, 0.5, 0.5, 0.0], [0.0, 1.0, -1.0, 0.0]]
)


class _Spectral2:
    """What a batch of 2x2 stiffness matrices gives the step, in entry-major arrays.

    ``K = [[a, b], [b, d]] = mean I + r U`` with ``mean = (a + d) / 2``,
    :math:`r = \\sqrt{((a - d) / 2)^2 + b^2}`, the unit matrix
    :math:`U = [[c_2, s_2], [s_2, -c_2]]`, :math:`(c_2, s_2) = ((a - d) / 2, b) / r`
    (0 where ``r = 0``), eigenvalues :math:`\\lambda_{1,2} = mean \\mp r`; a function of ``K`` is
    :math:`f(K) = \\tfrac12 (f_1 + f_2) I + \\tfrac12 (f_2 - f_1) U`, which needs
    neither the angle of the eigenvectors nor their matrix.

    Attributes
    ----------
    entries : ndarray, shape (3, N)
        ``((a - d) / 2, (a + d) / 2, b)`` of every environment.
    unit : ndarray, shape (2, 2, N)
        :math:`U`.
    coef : ndarray, shape (2, 6, N)
        Twice the step: output ``o`` (deflection, velocity) as a combination of the
        inputs ``(e, v, u, U e, U v, U u)`` (``u`` the force over the mass), with
        the coefficients :math:`f_1 + f_2` and :math:`f_2 - f_1`.
    stiffness_cost, log_k : ndarray
        The reward's stiffness term, shape (N,), and ``log K`` as
        ``(l_11, l_12, l_22)``, shape (3, N) (None without a reference).
    """

    __slots__ = ("entries", "unit", "coef", "stiffness_cost", "log_k")


class MassSpringDamperVectorEnv(VectorEnv):
    """``num_envs`` mass-spring-dampers stepped together, one numpy call per step.

    Each sub-environment is the :class:`~spd_envs.MassSpringDamperEnv` built
    from the same keyword arguments: same exact zero-order-hold step (modal;
    for 2x2 the closed-form spectral decomposition :math:`K = \\bar k I + r U`
    over the batch, the step being :math:`\\tfrac12 (f_1 + f_2) I + \\tfrac12
    (f_2 - f_1) U` of the modal coefficients :math:`f_{1,2}`; ``eigh`` for
    larger ``m``; one matrix exponential per environment for a full damping
    matrix), same reward, same ``info`` keys. ``reset(seed=s)`` seeds
    environment ``i`` with ``s + i`` as
    :class:`~gymnasium.vector.SyncVectorEnv` does, so both give the same
    episodes. Autoreset is Gymnasium's ``NEXT_STEP``: the step after an episode
    ends resets that environment (its action is ignored) and returns its first
    observation with reward 0; ``info`` holds the batched keys with their
    ``_key`` masks, as ``SyncVectorEnv`` builds them.

    Parameters
    ----------
    num_envs : int
        Number of environments ``N``, >= 1.
    max_episode_steps : int, optional
        Passed by ``gym.make_vec``; must equal the horizon when given (the
        environment truncates by itself after ``horizon`` steps).
    **kwargs
        The arguments of :class:`~spd_envs.MassSpringDamperEnv` (``render_mode``
        is not supported).

    Notes
    -----
    The action is a batch of stiffness matrices, an ``(N, m, m)`` array (or a
    sequence of ``N`` matrices): the action space is the batch of the
    :class:`~spd_envs.SPDSpace`, an :class:`~spd_envs.spaces.SPDBatchSpace` whose
    ``sample()`` is one ``(N, m, m)`` array. An invalid matrix raises a
    ``ValueError`` naming the environment; nothing is clipped. A batch equal bit
    for bit to the last step's (a held stiffness) reuses that step's validation,
    eigendecomposition and modal coefficients, which depend on the stiffness alone.
    The state is held entry-major, ``(m, N)``, so that each operation of a 2x2 step
    runs on contiguous rows; observations, rewards and ``info`` arrays are new
    arrays at every step.
    """

    metadata = {"autoreset_mode": AutoresetMode.NEXT_STEP}

    def __init__(self, num_envs: int = 1, max_episode_steps: int | None = None, **kwargs: Any):
        integer = isinstance(num_envs, (int, np.integer)) and not isinstance(num_envs, bool)
        if not integer or num_envs < 1:
            raise ValueError(f"num_envs must be an integer >= 1; found {num_envs!r}")
        if kwargs.get("render_mode") is not None:
            raise ValueError(
                "render_mode is not supported by the vectorized environment; use "
                'vectorization_mode="sync" to render'
            )
        kwargs.pop("render_mode", None)
        proto = MassSpringDamperEnv(**kwargs)
        if max_episode_steps is not None and max_episode_steps != proto.horizon:
            raise ValueError(
                f"max_episode_steps must equal the horizon ({proto.horizon}); found "
                f"{max_episode_steps!r} (pass horizon={max_episode_steps} instead)"
            )
        self.proto = proto
        self.num_envs = n = int(num_envs)
        self.single_observation_space = proto.observation_space
        self.single_action_space = proto.action_space
        self.observation_space = batch_space(proto.observation_space, n)
        self.action_space = batch_space(proto.action_space, n)
        self.metadata = dict(self.metadata)
        self.render_mode = None
        m = self.dim = proto.dim
        self.horizon = proto.horizon
        self._rngs: list[np.random.Generator | None] = [None] * n
        # entry-major: forces (m, N, horizon + 1), deflection from rest and velocity (2, m, N)
        self._forces = np.zeros((m, n, self.horizon + 1))
        self._forces_flat = self._forces.reshape(m, -1)
        self._modal2 = m == 2 and proto._damping_matrix is None
        if self._modal2:
            # the step's inputs (e, v, u = f / mass) and U applied to them, (6, 2, N);
            # the state is the first two
            self._inputs = np.zeros((6, 2, n))
            self._state = self._inputs[:2]
        else:
            self._state = np.zeros((2, m, n))
        # (N, m) views of the same memory, for reset and the general step
        self._deflection = self._state[0].T
        self._velocity = self._state[1].T
        self._rest = np.ascontiguousarray(proto.rest_position[:, None])
        self._obs_dim = proto.observation_space.shape[0]
        self._steps = np.zeros(n, dtype=np.int64)
        self._has_previous = np.zeros(n, dtype=bool)
        self._previous = np.zeros((n, m, m))
        self._cost_previous = np.broadcast_to(proto.initial_stiffness, (n, m, m)).copy()
        self._autoreset = np.zeros(n, dtype=bool)
        self._mandel = proto._mandel
        self._arange = np.arange(n)
        self._row_start = self._arange * (self.horizon + 1)
        self._next_forces = np.zeros((m, n))
        # (action bytes, what depends on the stiffness alone) of the last all-active step
        self._cache: tuple[bytes, Any] | None = None
        self._all_previous = False
        if self._modal2:
            self._new = np.empty((2, 2, n))
            self._previous3 = np.zeros((3, n))
            self._reference3 = (
                None if proto._reference_log is None
                else np.ascontiguousarray(proto._reference_log.reshape(-1, 4)[:, [0, 1, 3]].T)
            )

    # -- reset ---------------------------------------------------------------

    def reset(
        self, *, seed: int | list[int | None] | None = None, options: dict[str, Any] | None = None
    ) -> tuple[NDArray[Any], dict[str, Any]]:
        """Reset every environment; ``seed`` an int (``seed + i`` for env ``i``) or a list."""
        n = self.num_envs
        if seed is None:
            seeds: list[int | None] = [None] * n
        elif isinstance(seed, (int, np.integer)) and not isinstance(seed, bool):
            seeds = [int(seed) + i for i in range(n)]
        else:
            seeds = list(seed)
            if len(seeds) != n:
                raise ValueError(f"seed must be an int or a list of {n} seeds; found {seed!r}")
        self._start(np.ones(n, dtype=bool), seeds, options)
        self._autoreset[:] = False
        infos = {"time": np.zeros(n), "_time": np.ones(n, dtype=bool)}
        return self._observe(), infos

    def _start(
        self, mask: NDArray[np.bool_], seeds: list[int | None], options: dict[str, Any] | None
    ) -> None:
        proto, m = self.proto, self.dim
        options = {} if options is None else dict(options)
        unknown = set(options) - {"position", "velocity"}
        if unknown:
            raise ValueError(
                f"options accepts 'position' and 'velocity'; found unknown keys {sorted(unknown)}"
            )
        index = np.flatnonzero(mask)
        for key, default in (("position", proto.rest_position), ("velocity", np.zeros(m))):
            value = np.array(options.get(key, default), dtype=np.float64)
            if value.shape not in ((m,), (self.num_envs, m)) or not np.all(np.isfinite(value)):
                raise ValueError(
                    f"options[{key!r}] must be a finite ({m},) or ({self.num_envs}, {m}) array; "
                    f"found {value!r}"
                )
            if key == "position":
                self._deflection[index] = np.broadcast_to(value - proto.rest_position,
                                                          (self.num_envs, m))[index]
            else:
                self._velocity[index] = np.broadcast_to(value, (self.num_envs, m))[index]
        for i, s in zip(index, seeds):
            if s is not None or self._rngs[i] is None:
                self._rngs[i], _ = seeding.np_random(s)
        if len(index):
            forces = np.asarray(
                proto.force.sample_many([self._rngs[i] for i in index], proto.times, m),
                dtype=np.float64,
            )
            if forces.shape != (len(index), self.horizon + 1, m) or not np.all(
                np.isfinite(forces)
            ):
                raise ValueError(
                    f"force profile {proto.force!r} must give finite forces of shape "
                    f"({self.horizon + 1}, {m}) per episode; found shape {forces.shape[1:]}"
                )
            self._forces[:, index] = np.moveaxis(forces, -1, 0)
        self._steps[index] = 0
        self._has_previous[index] = False
        self._all_previous = self._all_previous and not len(index)
        self._cost_previous[index] = proto.initial_stiffness

    # -- step ----------------------------------------------------------------

    def step(
        self, actions: ArrayLike
    ) -> tuple[NDArray[Any], NDArray[np.float64], NDArray[np.bool_], NDArray[np.bool_], dict]:
        """Step every environment with its stiffness (autoreset ones are reset instead)."""
        k_all = self._as_batch(actions)
        if self._modal2:
            return self._step2(k_all)
        return self._step_any(k_all)

    def _step2(
        self, k_all: NDArray[np.float64]
    ) -> tuple[NDArray[Any], NDArray[np.float64], NDArray[np.bool_], NDArray[np.bool_], dict]:
        """The 2x2 modal step of every environment on entry-major ``(2, N)`` arrays.

        Environments being reset step with a placeholder stiffness (their action
        is ignored, as in ``SyncVectorEnv``) and get their first observation after.
        """
        proto, n = self.proto, self.num_envs
        resetting = self._autoreset
        everyone = not np.count_nonzero(resetting)
        if everyone:
            k, key = k_all, k_all.tobytes()
        else:
            k, key = k_all.copy(), None
            k[resetting] = proto.initial_stiffness
        inputs = self._inputs
        e = inputs[0]
        np.divide(self._next_forces, proto.mass, out=inputs[2])
        if self._cache is not None and key == self._cache[0]:
            spec = self._cache[1]
            # every environment's previous stiffness is this one, bit for bit
            energy = np.zeros(n)
        else:
            spec = self._spectral2(k)
            # e^T (K - K_prev) e / 2 from (half, mean, b) and
            # ((e_1^2 - e_2^2) / 2, (e_1^2 + e_2^2) / 2, e_1 e_2)
            outer = e[:, None] * e[None]
            quadratic = _HALF_MEAN_B[:3] @ outer.reshape(4, n)
            change = spec.entries - self._previous3
            change *= quadratic
            energy = np.add.reduce(change, axis=0)
            if not self._all_previous:
                energy[~self._has_previous] = 0.0
            self._previous3 = spec.entries
            self._cache = (key, spec) if everyone else None
        if not self._all_previous:
            self._has_previous[:] = True
            self._all_previous = True
        e_before = np.ascontiguousarray(e.T) if proto._costs_on else None

        np.einsum("cdn,idn->icn", spec.unit, inputs[:3], out=inputs[3:])
        new = self._new
        np.einsum("oin,icn->ocn", spec.coef, inputs, out=new)
        # the state (inputs[:2]): half of the sum with f_1 + f_2 and f_2 - f_1
        np.multiply(new, 0.5, out=self._state)
        e_new = self._state[0]
        steps = self._steps
        if not everyone:
            # the reference row of a resetting environment is not looked at
            reference_steps = np.where(resetting, 0, steps)
        steps += 1

        error2 = np.add.reduce(e_new * e_new, axis=0)
        # -(error2 / scale^2 + cost), each rounding as in the single environment
        reward_impedance = np.divide(error2, -proto.position_scale**2)
        reward_impedance -= spec.stiffness_cost
        reward = reward_impedance
        values: dict[str, NDArray[np.float64]] = {
            "time": steps * proto.dt,
            "tracking_error": np.sqrt(error2),
            # the cached array is handed out again: each step returns its own copy
            "stiffness_cost": spec.stiffness_cost.copy(),
            "reward_impedance": reward_impedance,
            "energy_injected": energy,
        }
        if spec.log_k is not None:
            ref = self._reference3[:, steps - 1 if everyone else reference_steps]
            diff = spec.log_k - ref
            diff *= diff
            diff[1] *= 2.0
            distance = np.sqrt(np.add.reduce(diff, axis=0))
            values["reference_distance"] = distance
            values["reward_reference"] = reward = -distance
        if e_before is not None:
            reward = reward - self._costs(k, e_before, self._arange, values)

        terminations = np.zeros(n, dtype=bool)
        truncations = steps >= self.horizon
        rewards = np.array(reward, dtype=np.float64)
        infos: dict[str, Any] = {}
        if everyone:
            mask = np.ones(n, dtype=bool)
            for name, value in values.items():
                infos[name], infos["_" + name] = value, mask.copy()
            self._autoreset = truncations.copy()
            return self._observe(), rewards, terminations, truncations, infos
        active = ~resetting
        rewards[resetting] = 0.0
        truncations[resetting] = False
        if active.any():
            for name, value in values.items():
                value[resetting] = 0.0
                infos[name], infos["_" + name] = value, active.copy()
        else:
            infos["time"], infos["_time"] = np.zeros(n), np.zeros(n, dtype=bool)
        self._start(resetting, [None] * int(resetting.sum()), None)
        infos["_time"][resetting] = True
        self._autoreset = truncations | terminations
        return self._observe(), rewards, terminations, truncations, infos

    def _spectral2(self, k: NDArray[np.float64]) -> _Spectral2:
        """Validation, eigenvalues and step coefficients of a batch of 2x2 stiffness matrices.

        A batch that fails the vectorized checks (asymmetric beyond the tolerance,
        eigenvalues outside the bounds, NaN or infinite: NaN compares false and an
        infinite entry gives a NaN eigenvalue) goes to :meth:`_recheck`, which
        raises the single environment's error naming the first bad entry.
        """
        proto, n = self.proto, self.num_envs
        space = proto.action_space
        spec = _Spectral2()
        w = np.empty((2, n))
        # an infinite entry gives NaN here (0 inf, inf - inf), to be reported below
        with np.errstate(invalid="ignore", over="ignore"):
            rows = _HALF_MEAN_B @ k.reshape(n, 4).T
            half, mean, b, asymmetry = rows
            # exactly symmetric (the usual case) passes the tolerance without its scale
            symmetric = not np.count_nonzero(asymmetry) or bool(
                (np.abs(asymmetry) <= SYMMETRY_RTOL * np.abs(k).max(axis=(1, 2))).all()
            )
            r = np.hypot(half, b)
            np.subtract(mean, r, out=w[0])
            np.add(mean, r, out=w[1])
        low = np.minimum.reduce(w[0])
        if not (
            symmetric
            and low > 0.0
            and low >= space.min_eig * (1.0 - EIG_RTOL)
            and np.maximum.reduce(w[1]) <= space.max_eig * (1.0 + EIG_RTOL)
        ):
            self._recheck(k)
        spec.entries = rows[:3]
        unit = spec.unit = np.empty((2, 2, n))
        # an isotropic stiffness (r = 0) has f_2 - f_1 = 0: any unit matrix serves
        np.divide(rows[0:3:2], r if np.minimum.reduce(r) > 0.0 else np.where(r > 0.0, r, 1.0),
                  out=unit[0])
        np.copyto(unit[1, 0], unit[0, 1])
        np.negative(unit[0, 0], out=unit[1, 1])

        modes = np.empty((2, 2, 3, n))
        omega2 = w / proto.mass
        if proto._damping_scalar is None:
            ratio_coefficients(omega2, proto.damping_ratio, proto.dt, modes)
        else:
            decay = np.full_like(omega2, 0.5 * proto._damping_scalar / proto.mass)
            out = (modes[:, 0, 0], modes[:, 0, 1], modes[:, 1, 0], modes[:, 1, 1])
            batched_mode_coefficients(
                omega2, decay, proto.dt, out + (modes[:, 0, 2], modes[:, 1, 2])
            )
        # 2 f(K) = (f_1 + f_2) I + (f_2 - f_1) U, per output and input
        coef = np.empty((2, 2, 3, n))
        np.add(modes[0], modes[1], out=coef[:, 0])
        np.subtract(modes[1], modes[0], out=coef[:, 1])
        spec.coef = coef.reshape(2, 6, n)
        # the trace over m = 2 is the mean
        spec.stiffness_cost = mean * (proto.stiffness_weight / proto.max_stiffness)
        spec.log_k = None
        if self._reference3 is not None:
            lw = np.log(w)
            log_k = spec.log_k = np.empty((3, n))
            np.add(lw[0], lw[1], out=log_k[1])
            log_k[1] *= 0.5
            half_log = lw[1] - lw[0]
            half_log *= 0.5
            np.multiply(half_log, unit[0, 0], out=log_k[0])
            np.subtract(log_k[1], log_k[0], out=log_k[2])
            log_k[0] += log_k[1]
            np.multiply(half_log, unit[0, 1], out=log_k[1])
        return spec

    def _recheck(self, k: NDArray[np.float64]) -> None:
        """The general checks of :meth:`_check` on a batch the closed form doubts.

        Raise the single environment's error naming the first invalid stiffness;
        return if every matrix passes (an eigenvalue within round-off of a bound).
        """
        self._check(k, self._arange)

    def _step_any(
        self, k_all: NDArray[np.float64]
    ) -> tuple[NDArray[Any], NDArray[np.float64], NDArray[np.bool_], NDArray[np.bool_], dict]:
        """The step of any dimension and damping: eigh, or a matrix exponential per env."""
        proto, n, m = self.proto, self.num_envs, self.dim
        resetting = self._autoreset.copy()
        everyone = not resetting.any()
        active = ~resetting
        # all active (the common case): basic slicing, no copies
        idx = self._arange if everyone else np.flatnonzero(active)
        sel: slice | NDArray[np.intp] = slice(None) if everyone else idx
        k = k_all[sel]
        # everything that depends on the stiffness alone (validation included) is
        # reused when the whole batch repeats the last step's bits exactly
        key = k_all.tobytes() if everyone else None
        cached = self._cache is not None and key == self._cache[0]
        if cached:
            w, v, modes, stiffness_cost, log_k = self._cache[1]
        else:
            w, v = self._check(k, idx)
            modes = self._modes(w)
            stiffness_cost = proto.stiffness_weight * w.sum(axis=-1) / (m * proto.max_stiffness)
            log_k = None if proto._reference_log is None else _log_from_eig(w, v)
        steps = self._steps[sel].copy()
        # a copy: the state is written before the costs read e
        e = self._deflection[sel].copy()
        vel = self._velocity[sel]
        f = self._next_forces.T[sel]
        if cached:
            # the previous stiffness of every environment is this one, bit for bit
            energy = np.zeros(n)
        else:
            energy = 0.5 * (_quad(k, e) - _quad(self._previous[sel], e))
            has_previous = self._has_previous[sel]
            if not has_previous.all():
                energy = np.where(has_previous, energy, 0.0)
        e_new, v_new = self._integrate(k, v, modes, e, vel, f)
        self._deflection[sel] = e_new
        self._velocity[sel] = v_new
        self._previous[sel] = k
        self._has_previous[sel] = True
        self._steps[sel] = steps + 1
        self._cache = (
            (key, (w, v, modes, stiffness_cost, log_k)) if everyone and not cached else
            self._cache if everyone else None
        )

        error2 = (e_new * e_new).sum(axis=-1)
        reward_impedance = -(error2 / proto.position_scale**2 + stiffness_cost)
        reward = reward_impedance
        values: dict[str, NDArray[np.float64]] = {
            "time": (steps + 1) * proto.dt,
            "tracking_error": np.sqrt(error2),
            "stiffness_cost": stiffness_cost.copy(),
            "reward_impedance": reward_impedance,
            "energy_injected": energy,
        }
        if log_k is not None:
            distance = np.sqrt(
                np.sum((log_k - proto._reference_log[steps]) ** 2, axis=(-2, -1))
            )
            values["reference_distance"] = distance
            values["reward_reference"] = reward = -distance
        if proto._costs_on:
            reward = reward - self._costs(k, e, idx, values)

        terminations = np.zeros(n, dtype=bool)
        infos: dict[str, Any] = {}
        if everyone:
            rewards = np.array(reward, dtype=np.float64)
            truncations = self._steps >= self.horizon
            for name, value in values.items():
                infos[name], infos["_" + name] = value, np.ones(n, dtype=bool)
            self._autoreset = truncations.copy()
            return self._observe(), rewards, terminations, truncations, infos
        rewards = np.zeros(n)
        rewards[sel] = reward
        truncations = np.zeros(n, dtype=bool)
        truncations[sel] = self._steps[sel] >= self.horizon
        for name, value in values.items() if idx.size else ():
            full = np.zeros(n)
            full[sel] = value
            infos[name], infos["_" + name] = full, active.copy()
        self._start(resetting, [None] * int(resetting.sum()), None)
        if "time" not in infos:
            infos["time"], infos["_time"] = np.zeros(n), np.zeros(n, dtype=bool)
        infos["time"][resetting] = 0.0
        infos["_time"][resetting] = True
        self._autoreset = truncations | terminations
        return self._observe(), rewards, terminations, truncations, infos

    def _as_batch(self, actions: ArrayLike) -> NDArray[np.float64]:
        n, m = self.num_envs, self.dim
        k = real_array(actions, "actions", finite=False, copy=False)
        if k.shape != (n, m, m):
            raise ValueError(
                f"actions must be a batch of {n} stiffness matrices, shape ({n}, {m}, {m}); "
                f"found shape {k.shape}"
            )
        return k

    def _check(
        self, k: NDArray[np.float64], idx: NDArray[np.intp]
    ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Eigendecomposition ``(N, m)``, ``(N, m, m)`` of valid actions; the single
        environment's error naming ``actions[idx[i]]`` otherwise."""
        space = self.proto.action_space
        n, m = k.shape[0], k.shape[-1]
        flat = k.reshape(n, m * m)
        finite = np.isfinite(flat).all(axis=-1)
        scale = np.abs(flat).max(axis=-1) if n else np.zeros(0)
        # inf - inf: a non-finite matrix, reported by space.eig below
        with np.errstate(invalid="ignore"):
            asym = (
                np.abs(flat - np.swapaxes(k, -1, -2).reshape(flat.shape)).max(axis=-1)
                if n else np.zeros(0)
            )
        ok = finite & (asym <= SYMMETRY_RTOL * scale)
        # entries near the largest float overflow the closed form: refused below
        with np.errstate(over="ignore", invalid="ignore"):
            w, v = batched_eigh(k if ok.all() else np.where(ok[:, None, None], k, 1.0))
        ok &= (
            (w[:, 0] > 0.0)
            & (w[:, 0] >= space.min_eig * (1.0 - EIG_RTOL))
            & (w[:, -1] <= space.max_eig * (1.0 + EIG_RTOL))
        )
        if not ok.all():
            bad = int(np.flatnonzero(~ok)[0])
            space.eig(k[bad], f"actions[{int(idx[bad])}]")
            raise ValueError(f"actions[{int(idx[bad])}] is not a valid stiffness")
        return w, v

    def _modes(self, w: NDArray[np.float64]) -> Any:
        """Modal ZOH coefficients of eigenvalues ``w``, six ``(N, m)`` arrays (None
        for a full damping matrix)."""
        proto = self.proto
        if proto._damping_matrix is not None:
            return None
        omega2 = w / proto.mass
        if proto._damping_scalar is None:
            a = proto.damping_ratio * np.sqrt(omega2)
        else:
            a = np.full_like(omega2, 0.5 * proto._damping_scalar / proto.mass)
        return batched_mode_coefficients(omega2, a, proto.dt)

    def _integrate(
        self,
        k: NDArray[np.float64],
        v: NDArray[np.float64],
        modes: Any,
        e: NDArray[np.float64],
        vel: NDArray[np.float64],
        f: NDArray[np.float64],
    ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Exact ZOH step in each eigenbasis (or by the matrix exponential)."""
        proto = self.proto
        mass, dt = proto.mass, proto.dt
        if modes is None:
            out = [
                expm_step(ki, proto._damping_matrix, mass, dt, ei, vi, fi)
                for ki, ei, vi, fi in zip(k, e, vel, f)
            ]
            shape = e.shape
            return (
                np.array([o[0] for o in out]).reshape(shape),
                np.array([o[1] for o in out]).reshape(shape),
            )
        p11, p12, p21, p22, ge, gv = modes
        em = np.einsum("bij,bi->bj", v, e)
        vm = np.einsum("bij,bi->bj", v, vel)
        um = np.einsum("bij,bi->bj", v, f) / mass
        en = p11 * em + p12 * vm + ge * um
        vn = p21 * em + p22 * vm + gv * um
        return np.einsum("bij,bj->bi", v, en), np.einsum("bij,bj->bi", v, vn)

    def _costs(
        self,
        k: NDArray[np.float64],
        e: NDArray[np.float64],
        idx: NDArray[np.intp],
        values: dict[str, NDArray[np.float64]],
    ) -> NDArray[np.float64]:
        """Batched :meth:`MassSpringDamperEnv._stiffness_costs`."""
        proto = self.proto
        prev = self._cost_previous[idx]
        injected = 0.5 * np.einsum("bi,bij,bj->b", e, k - prev, e)
        energy_cost = proto.energy_weight * np.maximum(injected, 0.0)
        rate_cost = np.zeros(len(idx))
        if proto.rate_weight > 0.0:
            # generalized eigenvalues of (K, K_prev): eigenvalues of L^-1 K L^-T
            chol = np.linalg.cholesky(prev)
            inv = np.linalg.inv(chol)
            mu = np.linalg.eigvalsh(inv @ k @ np.swapaxes(inv, -1, -2))
            rate_cost = proto.rate_weight * np.sum(np.log(mu) ** 2, axis=-1) / proto.dt
        self._cost_previous[idx] = k
        values["energy_cost"] = energy_cost
        values["rate_cost"] = rate_cost
        return energy_cost + rate_cost

    # -- observation -----------------------------------------------------------

    def _observe(self) -> NDArray[Any]:
        proto, n, m = self.proto, self.num_envs, self.dim
        out = np.empty((n, self._obs_dim))
        rows = out.T
        np.add(self._state[0], self._rest, out=rows[:m])
        rows[m : 2 * m] = self._state[1]
        # the forces of the next step, kept for it (nothing hands this array out)
        self._next_forces = self._forces_flat.take(self._row_start + self._steps, axis=1)
        rows[2 * m : 3 * m] = self._next_forces
        np.divide(self._steps, self.horizon, out=rows[3 * m])
        if proto._costs_on:
            row, col, weight = self._mandel
            out[:, 3 * m + 1 :] = self._cost_previous[:, row, col] * weight
        return out.astype(proto.dtype, copy=False)

    def close_extras(self, **kwargs: Any) -> None:
        """Nothing to release."""

    def __repr__(self) -> str:
        return f"MassSpringDamperVectorEnv(num_envs={self.num_envs}, dim={self.dim})"
