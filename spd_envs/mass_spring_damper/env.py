"""A virtual m-DoF mass-spring-damper whose action is a full SPD stiffness matrix.

The robot side of the paper's first experiment (Section IV): variable
impedance control of a point mass, the stiffness ellipsoid being the action.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from numpy.typing import ArrayLike, NDArray

from spd_envs._extras import install_hint
from spd_envs._validation import positive_float, real_array
from spd_envs.demonstration import Demonstration
from spd_envs.geometry.kernels import apply, mandel_indices
from spd_envs.geometry.spd2 import function_scalar
from spd_envs.manifold import check_spd
from spd_envs.mass_spring_damper.forces import ForceLike, make_force
from spd_envs.mass_spring_damper.integrator import expm_step, modal_step
from spd_envs.spaces import SPDSpace

__all__ = [
    "MassSpringDamperEnv",
    "msd_step",
    "DEFAULT_DT",
    "DEFAULT_HORIZON",
    "DEFAULT_MIN_STIFFNESS",
    "DEFAULT_MAX_STIFFNESS",
]

#: Control period in s (the demonstration's sample period).
DEFAULT_DT = 0.01
#: Steps per episode (the demonstration's 400 samples, 4 s).
DEFAULT_HORIZON = 400
#: Stiffness eigenvalue bounds in N/m; the demonstration uses 100 and 400.
DEFAULT_MIN_STIFFNESS = 10.0
DEFAULT_MAX_STIFFNESS = 1000.0
#: Bound of the unbounded observation entries (float32 max, as CartPole does);
#: keeps ``observation_space.sample()`` finite.
_UNBOUNDED = float(np.finfo(np.float32).max)

#: Largest memory, in bytes, of the per-step arrays an episode holds (times, forces).
MAX_EPISODE_MEMORY = 2 * 2**30


def _check_horizon(horizon: Any, m: int) -> int:
    """``horizon`` as an int, refusing one whose per-step arrays exceed the memory bound.

    Each step holds its time and force (float64) and the force as a list of
    floats: about :math:`64 + 64 m` bytes with the sampling's temporaries.
    """
    integral = isinstance(horizon, (int, np.integer)) or (
        isinstance(horizon, (float, np.floating)) and math.isfinite(horizon)
        and float(horizon).is_integer()
    )
    if isinstance(horizon, (bool, np.bool_)) or not integral or horizon < 1:
        raise ValueError(f"horizon must be an integer >= 1; found {horizon!r}")
    horizon = int(horizon)
    per_step = 64 + 64 * m
    largest = MAX_EPISODE_MEMORY // per_step - 1
    if horizon > largest:
        raise ValueError(
            f"horizon = {horizon} steps would need about {(horizon + 1) * per_step / 2**30:.1f} "
            f"GiB for the episode's times and forces, more than the "
            f"{MAX_EPISODE_MEMORY / 2**30:g} GiB limit "
            f"(spd_envs.mass_spring_damper.MAX_EPISODE_MEMORY); use horizon <= {largest}"
        )
    return horizon


# ---------------------------------------------------------------------------
# One validated step (the integration itself: integrator.py)
# ---------------------------------------------------------------------------


def msd_step(
    stiffness: ArrayLike,
    displacement: ArrayLike,
    velocity: ArrayLike,
    force: ArrayLike,
    *,
    dt: float,
    mass: float = 1.0,
    damping: float | ArrayLike | None = None,
    damping_ratio: float = 1.0,
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """One exact zero-order-hold step of :math:`M \\ddot e = -K e - D \\dot e + f`.

    ``e = x - x_eq`` is the displacement from the rest position; ``K`` and
    ``f`` are held over the step. With ``damping=None`` the damping is tied to
    the stiffness, :math:`D = 2 \\zeta (M^{1/2} K M^{1/2})^{1/2} = 2 \\zeta
    \\sqrt{M} K^{1/2}` (critical for :math:`\\zeta = 1`), so the modes decouple
    in the eigenbasis of ``K`` and each follows
    :func:`~spd_envs.mass_spring_damper.integrator.zoh_modal_coefficients`; a
    scalar damping :math:`D = d I` decouples the same way; a full damping matrix
    uses one matrix exponential.

    Parameters
    ----------
    stiffness : array_like, shape (m, m)
        SPD stiffness ``K`` in N/m.
    displacement, velocity, force : array_like, shape (m,)
        State at the start of the step and the held external force (N).
    dt : float
        Step in s.
    mass : float
        Scalar mass ``M`` in kg.
    damping : float or array_like (m, m), optional
        Fixed damping (N s/m); tied to ``K`` when None.
    damping_ratio : float
        :math:`\\zeta` of the tied damping.

    Returns
    -------
    displacement, velocity : ndarray, shape (m,)
        State at the end of the step.
    """
    k = check_spd(stiffness, "stiffness")
    if k.ndim != 2:
        raise ValueError(f"stiffness must have shape (m, m); found {k.shape}")
    m = k.shape[0]
    vectors = []
    for name, value in (("displacement", displacement), ("velocity", velocity), ("force", force)):
        arr = real_array(value, name, finite=False, copy=False)
        if arr.shape != (m,) or not np.all(np.isfinite(arr)):
            raise ValueError(f"{name} must be a finite ({m},) array; found {value!r}")
        vectors.append(arr)
    dt = _positive(dt, "dt")
    mass = _positive(mass, "mass")
    d_scalar, d_matrix = _parse_damping(damping, m)
    zeta = _non_negative(damping_ratio, "damping_ratio")
    e, v, f = vectors
    if d_matrix is not None:
        return expm_step(0.5 * (k + k.T), d_matrix, mass, dt, e, v, f)
    w, vec = np.linalg.eigh(0.5 * (k + k.T))
    e_new, v_new = modal_step(
        w.tolist(), vec.T.tolist(), e.tolist(), v.tolist(), f.tolist(), mass, dt, zeta, d_scalar
    )
    return np.array(e_new), np.array(v_new)


def _quad(w: list[float], vecs: list[list[float]], e: list[float]) -> float:
    """``e^T K e`` from the eigendecomposition of ``K``."""
    total = 0.0
    for lam, u in zip(w, vecs):
        p = 0.0
        for ui, ei in zip(u, e):
            p += ui * ei
        total += lam * p * p
    return total


def _from_lists(w: list[float], vecs: list[list[float]]) -> NDArray[np.float64]:
    """The symmetric matrix with eigenvalues ``w`` and eigenvectors the rows of ``vecs``."""
    u = np.array(vecs)
    out = (u.T * np.array(w)) @ u
    return 0.5 * (out + out.T)


def _affine_invariant2(a: NDArray[np.float64], b: NDArray[np.float64]) -> float:
    """Squared affine-invariant distance, the sum of the squared logs of the
    generalized eigenvalues of ``(b, a)``."""
    from scipy.linalg import eigvalsh

    return float(np.sum(np.log(eigvalsh(b, a)) ** 2))


def _positive(value: Any, name: str) -> float:
    return positive_float(value, name)


def _non_negative(value: Any, name: str) -> float:
    if isinstance(value, bool) or not np.isscalar(value) or not np.isfinite(value) or value < 0:
        raise ValueError(f"{name} must be a finite number >= 0; found {value!r}")
    return float(value)


def _parse_damping(
    damping: float | ArrayLike | None, m: int
) -> tuple[float | None, NDArray[np.float64] | None]:
    """``(scalar, None)``, ``(None, matrix)`` or ``(None, None)`` for tied damping."""
    if damping is None:
        return None, None
    if np.isscalar(damping):
        return _non_negative(damping, "damping"), None
    d = real_array(damping, "damping", finite=False, copy=False)
    if d.shape != (m, m) or not np.all(np.isfinite(d)):
        raise ValueError(
            f"damping must be None (tied to the stiffness), a number >= 0 or a finite "
            f"({m}, {m}) matrix; found shape {d.shape}"
        )
    if np.max(np.abs(d - d.T)) > 1e-8 * max(np.max(np.abs(d)), 1e-300):
        raise ValueError("damping must be a symmetric matrix; symmetrize it with (D + D^T) / 2")
    d = 0.5 * (d + d.T)
    if np.linalg.eigvalsh(d)[0] < 0:
        raise ValueError(
            "damping must be positive semi-definite; found a negative eigenvalue "
            f"{np.linalg.eigvalsh(d)[0]:.6g} (a negative damping injects energy)"
        )
    if np.allclose(d, d[0, 0] * np.eye(m), rtol=0.0, atol=0.0):
        return float(d[0, 0]), None
    return None, d


# ---------------------------------------------------------------------------
# Environment
# ---------------------------------------------------------------------------


class MassSpringDamperEnv(gym.Env[NDArray[np.float64], NDArray[np.float64]]):
    """
    ## Description

    A point mass in the plane (or in space with `dim=3`) tied to a rest position
    by a spring of **full SPD stiffness** `K` and a damper, and pushed by external
    forces: the virtual mass-spring-damper of the experiments of Abu-Dakka and
    Kyrki, "Geometry-aware Dynamic Movement Primitives" (ICRA 2020), Section IV,
    as in variable impedance control. The action is the stiffness matrix itself.

        M x'' = K (x_eq - x) - D x' + f_ext(t)

    - `M`: scalar mass (kg), `x_eq`: rest position (m), `K`: the action (N/m).
    - `D`: damping (N s/m), tied to `K` by default,
      `D = 2 zeta (M^1/2 K M^1/2)^1/2 = 2 zeta sqrt(M) K^1/2` with `zeta = 1`
      (critical damping along every axis of the stiffness ellipsoid), or fixed.
    - `K` and `f_ext` are held over each control step (zero-order hold) and the
      step is integrated **exactly**: for tied or scalar damping the modes decouple
      in the eigenbasis of `K` (closed form for the under-, critically and
      over-damped cases, see `zoh_modal_coefficients`); a full fixed damping
      matrix uses one matrix exponential per step.

    ## Action Space

    An `SPDSpace(dim, min_stiffness, max_stiffness)`: a symmetric `(dim, dim)`
    float64 matrix with eigenvalues in `[min_stiffness, max_stiffness]` (defaults
    10 and 1000 N/m). An action outside the space raises a `ValueError` that says
    why (wrong shape, NaN, not symmetric, not positive definite, eigenvalue out of
    bounds); nothing is clipped. `spd_envs.wrappers.ProjectAction` projects
    actions onto the space (opt-in); `spd_envs.wrappers.TangentAction` exposes a
    `Box(-1, 1, (dim (dim + 1) / 2,))` action for RL libraries.

    ## Observation Space

    A float64 `Box` of shape `(3 dim + 1,)`; for `dim = 2`:

    | Num | Observation                      | Min  | Max |
    |-----|----------------------------------|------|-----|
    | 0   | position x (m)                   | -inf | inf |
    | 1   | position y (m)                   | -inf | inf |
    | 2   | velocity x (m/s)                 | -inf | inf |
    | 3   | velocity y (m/s)                 | -inf | inf |
    | 4   | external force x (N)             | -inf | inf |
    | 5   | external force y (N)             | -inf | inf |
    | 6   | normalized time t / (horizon dt) | 0    | 1   |

    In general: positions `[0, dim)`, velocities `[dim, 2 dim)`, the external
    force that acts over the coming step `[2 dim, 3 dim)`, then the time. The
    "inf" bounds are the float32 maximum (as Gymnasium's CartPole), so that
    `observation_space.sample()` stays finite.

    ## Rewards

    Without a reference, a variable-impedance trade-off between the position
    error the disturbance causes and the stiffness spent to reject it:

        r_t = -( |x_{t+1} - x_eq|^2 / position_scale^2
                 + stiffness_weight * tr(K_t) / (dim * max_stiffness) )

    (defaults `position_scale = 0.05` m, `stiffness_weight = 1`: under the default
    force the best constant isotropic stiffness is about 500 N/m, mid-range, not
    a bound). With a
    reference stiffness profile (`reference=`), the reward is the negative
    Log-Euclidean distance `r_t = -|logm K_t - logm K_ref[t]|_F`.

    `info` reports, every step: `time` (s), `tracking_error` (`|x - x_eq|`, m),
    `stiffness_cost`, `reward_impedance`, `energy_injected` (J, below), and with a
    reference `reference_distance` and `reward_reference`.

    `energy_injected = 1/2 dx^T (K_t - K_{t-1}) dx` with `dx = x_t - x_eq` is the
    potential energy the stiffness change at step `t` injects (0 at the first
    step): varying stiffness can destabilize an impedance controller.

    ## Starting State

    At rest at the rest position (`x = x_eq`, `x' = 0`), as in the paper. The
    reset `options` `{"position": (dim,), "velocity": (dim,)}` start elsewhere.
    The external force profile is drawn at reset from the environment's
    generator (`reset(seed=...)`): same seed, same episode.

    ## Episode End

    No terminal state (`terminated` is always False). The episode truncates after
    `horizon` steps (default 400 steps of 0.01 s, the paper-like 4 s
    demonstration): the environment truncates by itself, so the registered id
    carries no `TimeLimit` and `gym.make(id, horizon=800)` runs 800 steps.
    Stepping past the horizon raises a `RuntimeError`.

    ## Arguments

    - `dim=2`: degrees of freedom `m` (>= 1).
    - `dt=0.01`: control period (s).
    - `horizon=None`: steps per episode; 400, or the reference's length.
    - `mass=1.0`: scalar mass (kg).
    - `min_stiffness=10.0`, `max_stiffness=1000.0`: eigenvalue bounds (N/m).
    - `damping=None`: None (tied to `K`), a number `d >= 0` (`D = d I`) or a
      symmetric PSD `(dim, dim)` matrix (N s/m).
    - `damping_ratio=1.0`: `zeta` of the tied damping.
    - `rest_position=None`: `x_eq` (m), zeros by default.
    - `force="random"`: the external force, see `spd_envs.forces.make_force`:
      `"random"` (smooth band-limited noise, 10 N RMS per axis, 0.2-2 Hz),
      `"pulses"`, `"sinusoid"`, `"none"`, a `ForceProfile`, a callable
      `fn(t) -> (dim,)` or an `(N, dim)` array.
    - `reference=None`: an `(T, dim, dim)` SPD stiffness profile or a
      `spd_envs.Demonstration`, `T >= horizon`; switches the reward.
    - `position_scale=0.05`, `stiffness_weight=1.0`: the trade-off reward.
    - `render_mode=None` or `"rgb_array"`: the mass trajectory with the current
      stiffness ellipse drawn at the mass (as in the paper's Fig. 1), matplotlib
      imported lazily.
    - `energy_weight=0.0`, `rate_weight=0.0`: costs of varying the stiffness,
      subtracted from the reward: `energy_weight * max(0, e^T (K - K_prev) e / 2)`
      (J injected into the spring by the switch, `e` the displacement) and
      `rate_weight * d_AI(K_prev, K)^2 / dt` (affine-invariant distance), in
      `info["energy_cost"]` and `info["rate_cost"]`. When either is on, the
      observation ends with the Mandel vector of `K_prev` (the stiffness held
      over the last step, `initial_stiffness` after a reset), so the reward
      stays a function of the observation and the action.
    - `initial_stiffness=None`: `K_prev` after a reset,
      `sqrt(min_stiffness max_stiffness) I` by default.
    - `dtype=np.float64`: dtype of the observation (`np.float32` for RL
      libraries); actions of any float dtype are accepted.

    ```python
    >>> import gymnasium as gym
    >>> import numpy as np
    >>> import spd_envs
    >>> env = gym.make("spd_envs/MassSpringDamper-v0")
    >>> obs, info = env.reset(seed=0)
    >>> obs.shape
    (7,)
    >>> obs, reward, terminated, truncated, info = env.step(200.0 * np.eye(2))

    ```

    ## Version History

    * v0: Initial version.
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 100}

    def __init__(
        self,
        dim: int = 2,
        dt: float = DEFAULT_DT,
        horizon: int | None = None,
        mass: float = 1.0,
        min_stiffness: float = DEFAULT_MIN_STIFFNESS,
        max_stiffness: float = DEFAULT_MAX_STIFFNESS,
        damping: float | ArrayLike | None = None,
        damping_ratio: float = 1.0,
        rest_position: ArrayLike | None = None,
        force: ForceLike = "random",
        reference: ArrayLike | Demonstration | None = None,
        position_scale: float = 0.05,
        stiffness_weight: float = 1.0,
        render_mode: str | None = None,
        energy_weight: float = 0.0,
        rate_weight: float = 0.0,
        initial_stiffness: ArrayLike | None = None,
        dtype: type | str = np.float64,
    ) -> None:
        if isinstance(dim, bool) or not isinstance(dim, (int, np.integer)) or dim < 1:
            raise ValueError(f"dim must be an integer >= 1; found {dim!r}")
        self.dim = m = int(dim)
        self.dt = _positive(dt, "dt")
        self.mass = _positive(mass, "mass")
        self.damping_ratio = _non_negative(damping_ratio, "damping_ratio")
        self._damping_scalar, self._damping_matrix = _parse_damping(damping, m)
        self.position_scale = _positive(position_scale, "position_scale")
        self.stiffness_weight = _non_negative(stiffness_weight, "stiffness_weight")
        self.action_space = SPDSpace(m, min_stiffness, max_stiffness)
        self.min_stiffness = self.action_space.min_eig
        self.max_stiffness = self.action_space.max_eig

        if rest_position is None:
            self.rest_position = np.zeros(m)
        else:
            self.rest_position = real_array(rest_position, "rest_position", finite=False)
            if self.rest_position.shape != (m,) or not np.all(np.isfinite(self.rest_position)):
                raise ValueError(
                    f"rest_position must be a finite ({m},) array; found {rest_position!r}"
                )

        self._reference_log: NDArray[np.float64] | None = None
        if reference is not None:
            ref = reference.X if isinstance(reference, Demonstration) else reference
            ref = check_spd(ref, "reference")
            if ref.ndim != 3 or ref.shape[1:] != (m, m):
                raise ValueError(
                    f"reference must have shape (T, {m}, {m}); found shape {ref.shape}"
                )
            self._reference_log = apply(ref, np.log)
        if horizon is None:
            horizon = DEFAULT_HORIZON if reference is None else self._reference_log.shape[0]
        self.horizon = _check_horizon(horizon, m)
        if self._reference_log is not None and self._reference_log.shape[0] < self.horizon:
            raise ValueError(
                f"reference must hold at least horizon = {self.horizon} stiffness matrices, "
                f"one per step; found {self._reference_log.shape[0]} (pass horizon=)"
            )
        self.force = make_force(force)
        self.force.validate(m, self.horizon + 1)
        self.times = self.dt * np.arange(self.horizon + 1)

        self._init_stiffness_costs(energy_weight, rate_weight, initial_stiffness, dtype)
        high = np.full(3 * m + 1 + self._n_previous, _UNBOUNDED, dtype=self.dtype)
        low = -high
        low[3 * m], high[3 * m] = 0.0, 1.0
        self.observation_space = spaces.Box(low=low, high=high, dtype=self.dtype)

        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(
                f"render_mode must be None or one of {self.metadata['render_modes']}; "
                f"found {render_mode!r}"
            )
        self.render_mode = render_mode
        self.metadata = {**self.metadata, "render_fps": max(1, round(1.0 / self.dt))}

        self._rest = self.rest_position.tolist()
        self._reference_rows = (
            None if self._reference_log is None else self._reference_log.reshape(-1, m * m).tolist()
        )
        self._forces = np.zeros((self.horizon + 1, m))
        self._force_rows = self._forces.tolist()
        self._step = 0
        # Plain-float state and eigendecomposition: see integrator.mode_coefficients.
        self._position = list(self._rest)
        self._velocity = [0.0] * m
        self._eig: tuple[list[float], list[list[float]]] | None = None
        self._trajectory: list[list[float]] = []
        self._stiffness_history: list[NDArray[np.float64]] = []

    # -- Gymnasium API ------------------------------------------------------

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[NDArray[np.float64], dict[str, Any]]:
        """Start at rest at the rest position (or at ``options``) and draw the forces."""
        super().reset(seed=seed)
        m = self.dim
        if options is not None and not isinstance(options, Mapping):
            raise ValueError(
                "options must be None or a dict with keys 'position' and/or 'velocity' "
                f"(each a ({m},) array); found {type(options).__name__} {options!r:.60}"
            )
        options = {} if options is None else dict(options)
        unknown = set(options) - {"position", "velocity"}
        if unknown:
            raise ValueError(
                f"options accepts 'position' and 'velocity'; found unknown keys {sorted(unknown)}"
            )
        state = {}
        for key, default in (("position", self.rest_position), ("velocity", np.zeros(m))):
            value = real_array(options.get(key, default), f"options[{key!r}]")
            if value.shape != (m,) or not np.all(np.isfinite(value)):
                raise ValueError(f"options[{key!r}] must be a finite ({m},) array; found {value!r}")
            state[key] = value
        self._position = state["position"].tolist()
        self._velocity = state["velocity"].tolist()
        forces = np.asarray(self.force.sample(self.np_random, self.times, m), dtype=np.float64)
        if forces.shape != (self.horizon + 1, m) or not np.all(np.isfinite(forces)):
            raise ValueError(
                f"force profile {self.force!r} must give finite forces of shape "
                f"({self.horizon + 1}, {m}); found shape {forces.shape}"
            )
        self._forces = forces
        self._force_rows = forces.tolist()
        self._step = 0
        self._eig = None
        self._trajectory = [list(self._position)] if self.render_mode else []
        self._stiffness_history = []
        self._previous = self._initial_eig
        return self._get_obs(), {"time": 0.0}

    def step(
        self, action: ArrayLike
    ) -> tuple[NDArray[np.float64], float, bool, bool, dict[str, Any]]:
        """Hold the stiffness ``action`` over one control period and integrate exactly."""
        k = self._step
        if k >= self.horizon:
            raise RuntimeError(
                f"the episode ended after horizon = {self.horizon} steps; call reset() "
                "(or pass a larger horizon=)"
            )
        w, vecs = self.action_space.eig_lists(action)
        m = self.dim
        e = [x - r for x, r in zip(self._position, self._rest)]
        energy = 0.0 if self._eig is None else 0.5 * (_quad(w, vecs, e) - _quad(*self._eig, e))
        f = self._force_rows[k]
        if self._damping_matrix is None:
            e_new, v_new = modal_step(
                w, vecs, e, self._velocity, f, self.mass, self.dt,
                self.damping_ratio, self._damping_scalar,
            )
        else:
            e_arr, v_arr = expm_step(
                _from_lists(w, vecs), self._damping_matrix, self.mass, self.dt,
                np.array(e), np.array(self._velocity), np.array(f),
            )
            e_new, v_new = e_arr.tolist(), v_arr.tolist()
        self._position = [r + x for r, x in zip(self._rest, e_new)]
        self._velocity = v_new
        self._eig = (w, vecs)
        self._step = k + 1
        if self.render_mode:
            self._trajectory.append(list(self._position))
            self._stiffness_history.append(_from_lists(w, vecs))

        error2 = 0.0
        for x in e_new:
            error2 += x * x
        stiffness_cost = self.stiffness_weight * sum(w) / (m * self.max_stiffness)
        reward_impedance = -(error2 / self.position_scale**2 + stiffness_cost)
        info = {
            "time": (k + 1) * self.dt,
            "tracking_error": math.sqrt(error2),
            "stiffness_cost": stiffness_cost,
            "reward_impedance": reward_impedance,
            "energy_injected": energy,
        }
        reward = reward_impedance
        if self._reference_rows is not None:
            distance = self._reference_distance(w, vecs, k)
            info["reference_distance"] = distance
            info["reward_reference"] = reward = -distance
        if self._costs_on:
            reward -= self._stiffness_costs(w, vecs, e, info)
        truncated = self._step >= self.horizon
        return self._get_obs(), reward, False, truncated, info

    def _reference_distance(self, w: list[float], vecs: list[list[float]], k: int) -> float:
        """Log-Euclidean distance :math:`\\|\\log K - \\log K^{ref}_k\\|_F` of the action.

        From the action's eigendecomposition: the closed form of
        :mod:`spd_envs.geometry.spd2` on floats for 2x2 (a step costs tens of
        microseconds, numpy calls several each), ``V log(W) V^T`` otherwise.
        """
        if self.dim == 2:
            (c, s) = vecs[1]
            l11, l12, l22 = function_scalar(math.log(w[0]), math.log(w[1]), c, s)
            r11, r12, _, r22 = self._reference_rows[k]
            return math.sqrt((l11 - r11) ** 2 + 2.0 * (l12 - r12) ** 2 + (l22 - r22) ** 2)
        log_k = _from_lists(np.log(w).tolist(), vecs)
        return float(np.linalg.norm(log_k - self._reference_log[k]))

    def _get_obs(self) -> NDArray[np.float64]:
        return np.array(
            self._position
            + self._velocity
            + self._force_rows[self._step]
            + [self._step / self.horizon]
            + self._previous_mandel(),
            dtype=self.dtype,
        )

    # -- Costs of varying stiffness ------------------------------------------

    def _init_stiffness_costs(
        self,
        energy_weight: float,
        rate_weight: float,
        initial_stiffness: ArrayLike | None,
        dtype: type | str,
    ) -> None:
        """Validate the options of the stiffness-variation costs and the observation dtype."""
        self.energy_weight = _non_negative(energy_weight, "energy_weight")
        self.rate_weight = _non_negative(rate_weight, "rate_weight")
        try:
            self.dtype = np.dtype(dtype).type
        except TypeError:
            raise ValueError(f"dtype must be np.float64 or np.float32; found {dtype!r}") from None
        if self.dtype not in (np.float64, np.float32):
            raise ValueError(f"dtype must be np.float64 or np.float32; found {dtype!r}")
        self._costs_on = self.energy_weight > 0.0 or self.rate_weight > 0.0
        m = self.dim
        if initial_stiffness is None:
            initial_stiffness = math.sqrt(self.min_stiffness * self.max_stiffness) * np.eye(m)
        self.initial_stiffness = self.action_space.check(
            np.asarray(initial_stiffness, dtype=np.float64), "initial_stiffness"
        )
        self._initial_eig = self.action_space.eig_lists(self.initial_stiffness)
        self._previous = self._initial_eig
        self._n_previous = m * (m + 1) // 2 if self._costs_on else 0
        self._mandel = mandel_indices(m)

    def _previous_mandel(self) -> list[float]:
        """Mandel vector of the stiffness held over the last step (``initial_stiffness``
        after a reset), observed when a stiffness-variation cost is on."""
        if not self._costs_on:
            return []
        row, col, weight = self._mandel
        k = _from_lists(*self._previous)
        return (k[row, col] * weight).tolist()

    def _stiffness_costs(
        self, w: list[float], vecs: list[list[float]], e: list[float], info: dict[str, Any]
    ) -> float:
        """Costs of varying the stiffness from the observed previous one, added to ``info``.

        .. math:: c_E = w_E \\max\\big(0, \\tfrac12 e^T (K - K_{prev}) e\\big), \\qquad
                  c_R = w_R\\, d_{AI}(K_{prev}, K)^2 / \\delta t

        ``e`` is the displacement at the switch (the energy the switch injects
        into the spring) and :math:`d_{AI}` the affine-invariant distance, so
        :math:`c_R` sums to :math:`w_R \\int \\|\\dot K\\|_K^2 dt`.
        """
        previous = self._previous
        self._previous = (w, vecs)
        injected = 0.5 * (_quad(w, vecs, e) - _quad(*previous, e))
        energy_cost = self.energy_weight * max(injected, 0.0)
        rate_cost = 0.0
        if self.rate_weight > 0.0:
            d2 = _affine_invariant2(_from_lists(*previous), _from_lists(w, vecs))
            rate_cost = self.rate_weight * d2 / self.dt
        info["energy_cost"] = energy_cost
        info["rate_cost"] = rate_cost
        return energy_cost + rate_cost

    # -- State accessors ----------------------------------------------------

    @property
    def position(self) -> NDArray[np.float64]:
        """Current position of the mass (a copy)."""
        return np.array(self._position)

    @property
    def velocity(self) -> NDArray[np.float64]:
        """Current velocity of the mass (a copy)."""
        return np.array(self._velocity)

    @property
    def stiffness(self) -> NDArray[np.float64] | None:
        """Stiffness held over the last step (None before the first step)."""
        return None if self._eig is None else _from_lists(*self._eig)

    @property
    def forces(self) -> NDArray[np.float64]:
        """External forces of the episode at ``times``, shape ``(horizon + 1, dim)``."""
        return self._forces.copy()

    def damping_matrix(self, stiffness: ArrayLike) -> NDArray[np.float64]:
        """The damping ``D`` used with ``stiffness`` (tied or fixed), N s/m."""
        k, w, vec = self.action_space.eig(stiffness, "stiffness")
        if self._damping_matrix is not None:
            return self._damping_matrix.copy()
        if self._damping_scalar is not None:
            return self._damping_scalar * np.eye(self.dim)
        d = (vec * (2.0 * self.damping_ratio * np.sqrt(self.mass * w))) @ vec.T
        return 0.5 * (d + d.T)

    # -- Rendering ----------------------------------------------------------

    def render(self) -> NDArray[np.uint8] | None:
        """RGB image of the trajectory with the current stiffness ellipse at the mass.

        An ellipse is the image of the unit circle by ``K`` (semi-axes
        proportional to the eigenvalues, along the eigenvectors; for
        ``dim = 3`` its shadow on the x-y plane), scaled so that
        ``max_stiffness`` spans a quarter of the half-view; the current one is
        green, a faded one marks every tenth of the horizon. Needs matplotlib.
        """
        if self.render_mode is None:
            gym.logger.warn(
                "render() called without a render_mode; pass render_mode='rgb_array' "
                "when making the environment"
            )
            return None
        try:
            from matplotlib.backends.backend_agg import FigureCanvasAgg
            from matplotlib.figure import Figure
            from matplotlib.patches import Polygon
        except ImportError as exc:
            raise gym.error.DependencyNotInstalled(
                f"rendering needs matplotlib: {install_hint('plot')}"
            ) from exc

        def planar(p: NDArray[np.float64]) -> NDArray[np.float64]:
            return p[:2] if self.dim > 1 else np.array([p[0], 0.0])

        points = self._trajectory or [self._position]
        traj = np.array([planar(np.asarray(p)) for p in points])
        centre, rest = traj[-1], planar(self.rest_position)
        span = max(0.2, 1.2 * float(np.max(np.abs(traj - rest))))
        fig = Figure(figsize=(4, 4), dpi=100)
        canvas = FigureCanvasAgg(fig)
        ax = fig.add_axes((0.2, 0.12, 0.76, 0.8))
        ax.plot(traj[:, 0], traj[:, 1], color="0.3", lw=1.0)
        if self.dim > 1 and self._stiffness_history:
            angle = np.linspace(0.0, 2.0 * np.pi, 65)
            circle = np.stack([np.cos(angle), np.sin(angle)])
            scale = 0.25 * span / self.max_stiffness
            every = max(1, self.horizon // 10)
            last = len(self._stiffness_history) - 1
            for k, stiffness in enumerate(self._stiffness_history):
                if k % every and k != last:
                    continue
                # {K u : |u| = 1} projected on x-y has shape matrix (K K)[:2, :2].
                w2, v2 = np.linalg.eigh((stiffness @ stiffness)[:2, :2])
                axes = scale * (v2 * np.sqrt(np.maximum(w2, 0.0))) @ circle
                current = k == last
                ax.add_patch(
                    Polygon(
                        (traj[k + 1, :, None] + axes).T,
                        closed=True,
                        fc=(0.2, 0.6, 0.3, 0.45 if current else 0.12),
                        ec="tab:green" if current else "0.6",
                    )
                )
        ax.plot(*centre, "o", color="k", ms=4)
        ax.set_xlim(rest[0] - span, rest[0] + span)
        ax.set_ylim(rest[1] - span, rest[1] + span)
        ax.set_aspect("equal")
        ax.set_xlabel("x (m)")
        ax.set_ylabel("y (m)")
        ax.set_title(f"t = {self._step * self.dt:.2f} s", fontsize=9)
        canvas.draw()
        image = np.asarray(canvas.buffer_rgba())[..., :3].copy()
        fig.clear()
        return image

    def close(self) -> None:
        """Nothing to release: figures are created and dropped per render."""
