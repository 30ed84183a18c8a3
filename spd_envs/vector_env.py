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

from spd_envs.mass_spring_damper import MassSpringDamperEnv, _expm_step
from spd_envs.spaces import EIG_RTOL, SYMMETRY_RTOL

__all__ = ["MassSpringDamperVectorEnv", "batched_eigh", "batched_mode_coefficients"]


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


def batched_mode_coefficients(
    omega2: NDArray[np.float64],
    a: NDArray[np.float64],
    h: float,
    out: tuple[NDArray[np.float64], ...] | None = None,
) -> tuple[NDArray[np.float64], ...]:
    """:func:`~spd_envs.mass_spring_damper.zoh_modal_coefficients` on arrays of modes.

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


def _modal2(
    cs: NDArray[np.float64],
    sn: NDArray[np.float64],
    e: NDArray[np.float64],
    vel: NDArray[np.float64],
    u: NDArray[np.float64],
    modes: NDArray[np.float64],
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """The modal step of 2x2 stiffness matrices, all modes and components at once.

    ``modes[j, o, i]`` (shape ``(2, 2, 3, N)``) is the coefficient of input ``i``
    (deflection, velocity, force / mass) in output ``o`` (deflection, velocity) of
    mode ``j``: ``[[p11, p12, gain_e], [p21, p22, gain_v]]``; the eigenvectors are
    ``(-s, c)`` (mode 1) and ``(c, s)`` (mode 2).
    """
    n = len(cs)
    # component-major (2, 3, N): every operation below runs on contiguous rows
    x = np.empty((2, 3, n))
    x[:, 0], x[:, 1], x[:, 2] = e.T, vel.T, u.T
    xm = np.empty((2, 3, n))
    np.subtract(cs * x[1], sn * x[0], out=xm[0])
    np.add(cs * x[0], sn * x[1], out=xm[1])
    t = modes * xm[:, None]
    y = t[:, :, 0] + t[:, :, 1] + t[:, :, 2]
    out = np.empty((2, 2, n))
    np.subtract(cs * y[1], sn * y[0], out=out[:, 0])
    np.add(cs * y[0], sn * y[1], out=out[:, 1])
    return out[0].T, out[1].T


def _log_from_eig(w: NDArray[np.float64], v: Any) -> NDArray[np.float64]:
    """``V diag(log w) V^T`` (``v = (cos, sin)`` for 2x2)."""
    lw = np.log(w)
    if isinstance(v, tuple):
        cs, sn = v
        out = np.empty((len(w), 2, 2))
        out[:, 0, 0] = sn * sn * lw[:, 0] + cs * cs * lw[:, 1]
        out[:, 1, 1] = cs * cs * lw[:, 0] + sn * sn * lw[:, 1]
        out[:, 0, 1] = out[:, 1, 0] = cs * sn * (lw[:, 1] - lw[:, 0])
        return out
    return np.einsum("bij,bj,bkj->bik", v, lw, v)


def _quad(k: NDArray[np.float64], e: NDArray[np.float64]) -> NDArray[np.float64]:
    """``e^T K e`` for a batch; a 2x2 ``k`` may carry leading batches, ``(..., N, 2, 2)``."""
    if k.shape[-1] == 2:
        e0, e1 = e[:, 0], e[:, 1]
        return (
            k[..., 0, 0] * e0 * e0
            + (k[..., 0, 1] + k[..., 1, 0]) * e0 * e1
            + k[..., 1, 1] * e1 * e1
        )
    return np.einsum("bi,bij,bj->b", e, k, e)


class MassSpringDamperVectorEnv(VectorEnv):
    """``num_envs`` mass-spring-dampers stepped together, one numpy call per step.

    Each sub-environment is the :class:`~spd_envs.MassSpringDamperEnv` built
    from the same keyword arguments: same exact zero-order-hold step (modal,
    the 2x2 eigendecomposition in closed form over the batch; one matrix
    exponential per environment for a full damping matrix), same reward, same
    ``info`` keys. ``reset(seed=s)`` seeds environment ``i`` with ``s + i`` as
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
    :class:`~spd_envs.SPDSpace` (a ``Tuple``). An invalid matrix raises a
    ``ValueError`` naming the environment; nothing is clipped. A batch equal bit
    for bit to the last step's (a held stiffness) reuses that step's validation,
    eigendecomposition and modal coefficients, which depend on the stiffness alone.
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
        self._forces = np.zeros((n, self.horizon + 1, m))
        self._position = np.broadcast_to(proto.rest_position, (n, m)).copy()
        self._velocity = np.zeros((n, m))
        self._steps = np.zeros(n, dtype=np.int64)
        self._has_previous = np.zeros(n, dtype=bool)
        # [this step's stiffness, the previous one]: both energy quadratic forms in one pass
        self._pair = np.zeros((2, n, m, m))
        self._previous = self._pair[1]
        self._cost_previous = np.broadcast_to(proto.initial_stiffness, (n, m, m)).copy()
        self._autoreset = np.zeros(n, dtype=bool)
        self._mandel = proto._mandel
        self._arange = np.arange(n)
        self._row_start = self._arange * (self.horizon + 1)
        self._next_forces = np.zeros((n, m))
        # (action bytes, w, v, modes, stiffness cost, log K) of the last all-active step
        self._cache: tuple[Any, ...] | None = None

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
            target = self._position if key == "position" else self._velocity
            target[index] = np.broadcast_to(value, (self.num_envs, m))[index]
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
            self._forces[index] = forces
        self._steps[index] = 0
        self._has_previous[index] = False
        self._cost_previous[index] = proto.initial_stiffness

    # -- step ----------------------------------------------------------------

    def step(
        self, actions: ArrayLike
    ) -> tuple[NDArray[Any], NDArray[np.float64], NDArray[np.bool_], NDArray[np.bool_], dict]:
        """Step every environment with its stiffness (autoreset ones are reset instead)."""
        proto, n, m = self.proto, self.num_envs, self.dim
        k_all = self._as_batch(actions)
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
            _, w, v, modes, stiffness_cost, log_k = self._cache
        else:
            w, v = self._check(k, idx)
            modes = self._modes(w)
            # for 2x2 w is a view of mode-major (2, N) rows: add them, as sum would
            w_sum = w.T[0] + w.T[1] if m == 2 else w.sum(axis=-1)
            stiffness_cost = proto.stiffness_weight * w_sum / (m * proto.max_stiffness)
            log_k = None if proto._reference_log is None else _log_from_eig(w, v)
        steps = self._steps[sel].copy()
        rest = proto.rest_position
        e = self._position[sel] - rest
        vel = self._velocity[sel]
        f = self._next_forces[sel]
        if cached:
            # the previous stiffness of every environment is this one, bit for bit
            energy = np.zeros(n)
        elif everyone and m == 2:
            self._pair[0] = k
            q = _quad(self._pair, e)
            energy = 0.5 * (q[0] - q[1])
            has_previous = self._has_previous
            if not has_previous.all():
                energy = np.where(has_previous, energy, 0.0)
        else:
            energy = 0.5 * (_quad(k, e) - _quad(self._previous[sel], e))
            has_previous = self._has_previous[sel]
            if not has_previous.all():
                energy = np.where(has_previous, energy, 0.0)
        e_new, v_new = self._integrate(k, v, modes, e, vel, f)
        self._position[sel] = rest + e_new
        self._velocity[sel] = v_new
        self._previous[sel] = k
        self._has_previous[sel] = True
        self._steps[sel] = steps + 1
        self._cache = (
            (key, w, v, modes, stiffness_cost, log_k) if everyone and not cached else
            self._cache if everyone else None
        )

        error2 = (e_new * e_new).sum(axis=-1)
        reward_impedance = -(error2 / proto.position_scale**2 + stiffness_cost)
        reward = reward_impedance
        values: dict[str, NDArray[np.float64]] = {
            "time": (steps + 1) * proto.dt,
            "tracking_error": np.sqrt(error2),
            # the cached array is handed out again: each step returns its own copy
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
            mask = np.ones(n, dtype=bool)
            for key, value in values.items():
                infos[key], infos["_" + key] = value, mask.copy()
            self._autoreset = truncations.copy()
            return self._observe(), rewards, terminations, truncations, infos
        rewards = np.zeros(n)
        rewards[sel] = reward
        truncations = np.zeros(n, dtype=bool)
        truncations[sel] = self._steps[sel] >= self.horizon
        for key, value in values.items() if idx.size else ():
            full = np.zeros(n)
            full[sel] = value
            infos[key], infos["_" + key] = full, active.copy()
        if resetting.any():
            self._start(resetting, [None] * int(resetting.sum()), None)
            if "time" not in infos:
                infos["time"], infos["_time"] = np.zeros(n), np.zeros(n, dtype=bool)
            infos["time"][resetting] = 0.0
            infos["_time"][resetting] = True
        self._autoreset = truncations | terminations
        return self._observe(), rewards, terminations, truncations, infos

    def _as_batch(self, actions: ArrayLike) -> NDArray[np.float64]:
        n, m = self.num_envs, self.dim
        try:
            k = np.asarray(actions, dtype=np.float64)
        except (TypeError, ValueError) as exc:
            raise ValueError(f"actions must be a real ({n}, {m}, {m}) array; {exc}") from None
        if k.shape != (n, m, m):
            raise ValueError(
                f"actions must be a batch of {n} stiffness matrices, shape ({n}, {m}, {m}); "
                f"found shape {k.shape}"
            )
        return k

    def _check(self, k: NDArray[np.float64], idx: NDArray[np.intp]) -> tuple[Any, Any]:
        """Eigendecomposition of valid actions; the single environment's error otherwise.

        For 2x2 the eigenvectors are returned as ``(cos, sin)`` of the major axis
        (:func:`batched_eigh`'s closed form), otherwise as an ``(N, m, m)`` array.
        """
        space = self.proto.action_space
        n, m = k.shape[0], k.shape[-1]
        flat = k.reshape(n, m * m)
        if m == 2 and n:
            # a NaN or an infinity fails one of the comparisons below (NaN compares
            # false and propagates through max/min; an infinite entry gives an
            # infinite or NaN eigenvalue), so the general path reports it
            a, d = flat[:, 0], flat[:, 3]
            b = 0.5 * (flat[:, 1] + flat[:, 2])
            # exactly symmetric (the usual case) passes the tolerance without its scale
            if (flat[:, 1] == flat[:, 2]).all() or (
                np.abs(flat[:, 1] - flat[:, 2]) <= SYMMETRY_RTOL * np.abs(flat).max(axis=1)
            ).all():
                half = 0.5 * (a - d)
                mean = 0.5 * (a + d)
                r = np.hypot(half, b)
                # mode-major (2, N): each eigenvalue's batch contiguous for the modal step
                wt = np.empty((2, n))
                np.subtract(mean, r, out=wt[0])
                np.add(mean, r, out=wt[1])
                low = wt[0].min()
                if (
                    low > 0.0
                    and low >= space.min_eig * (1.0 - EIG_RTOL)
                    and wt[1].max() <= space.max_eig * (1.0 + EIG_RTOL)
                ):
                    theta = 0.5 * np.arctan2(b, half)
                    return wt.T, (np.cos(theta), np.sin(theta))
        finite = np.isfinite(flat).all(axis=-1)
        scale = np.abs(flat).max(axis=-1) if n else np.zeros(0)
        asym = (
            np.abs(flat - np.swapaxes(k, -1, -2).reshape(flat.shape)).max(axis=-1)
            if n else np.zeros(0)
        )
        ok = finite & (asym <= SYMMETRY_RTOL * scale)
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
        if m == 2:
            return w, (v[:, 0, 1], v[:, 1, 1])
        return w, v

    def _modes(self, w: NDArray[np.float64]) -> Any:
        """Modal ZOH coefficients of eigenvalues ``w`` (None for a full damping matrix).

        For 2x2 the ``(2, 2, 3, N)`` array of :func:`_modal2`, otherwise the six
        ``(N, m)`` arrays.
        """
        proto = self.proto
        if proto._damping_matrix is not None:
            return None
        if self.dim == 2:
            # (2, N), a view when w comes from the closed form of _check
            w = np.ascontiguousarray(w.T)
        omega2 = w / proto.mass
        if proto._damping_scalar is None:
            a = proto.damping_ratio * np.sqrt(omega2)
        else:
            a = np.full_like(omega2, 0.5 * proto._damping_scalar / proto.mass)
        if self.dim != 2:
            return batched_mode_coefficients(omega2, a, proto.dt)
        modes = np.empty((2, 2, 3, omega2.shape[1]))
        out = (modes[:, 0, 0], modes[:, 0, 1], modes[:, 1, 0], modes[:, 1, 1])
        batched_mode_coefficients(omega2, a, proto.dt, out + (modes[:, 0, 2], modes[:, 1, 2]))
        return modes

    def _integrate(
        self,
        k: NDArray[np.float64],
        v: Any,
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
                _expm_step(ki, proto._damping_matrix, mass, dt, ei, vi, fi)
                for ki, ei, vi, fi in zip(k, e, vel, f)
            ]
            shape = e.shape
            return (
                np.array([o[0] for o in out]).reshape(shape),
                np.array([o[1] for o in out]).reshape(shape),
            )
        if self.dim == 2:
            # eigenvectors (-s, c) and (c, s) of the closed form
            cs, sn = v
            return _modal2(cs, sn, e, vel, f / mass, modes)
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
        out = np.empty((n, self.single_observation_space.shape[0]))
        out[:, :m] = self._position
        out[:, m : 2 * m] = self._velocity
        # the forces of the next step, kept for it (nothing hands this array out)
        self._next_forces = np.take(
            self._forces.reshape(-1, m), self._row_start + self._steps, axis=0
        )
        out[:, 2 * m : 3 * m] = self._next_forces
        out[:, 3 * m] = self._steps / self.horizon
        if proto._costs_on:
            row, col, weight = self._mandel
            out[:, 3 * m + 1 :] = self._cost_previous[:, row, col] * weight
        return out.astype(proto.dtype, copy=False)

    def close_extras(self, **kwargs: Any) -> None:
        """Nothing to release."""

    def __repr__(self) -> str:
        return f"MassSpringDamperVectorEnv(num_envs={self.num_envs}, dim={self.dim})"

