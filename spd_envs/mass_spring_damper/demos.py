"""Demonstrations used by the paper's experiments.

All the settings of the paper's demonstration live here, with their defaults;
the paper gives none of them, so each is a documented choice of this package.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from spd_envs._validation import positive_float, positive_int
from spd_envs.demonstration import Demonstration
from spd_envs.mass_spring_damper.forces import ForceLike

__all__ = ["rotating_stiffness", "rotating_stiffness_profile", "minimum_jerk", "DEFAULT_FORCE"]

#: Default stiffness eigenvalues in N/m: major axis first (horizontal at the start).
DEFAULT_EIGENVALUES = (400.0, 100.0)


def minimum_jerk(u: ArrayLike) -> NDArray[np.float64]:
    """Minimum-jerk interpolation ``10 u^3 - 15 u^4 + 6 u^5`` on ``[0, 1]``.

    Zero velocity and acceleration at both ends, so the rotation starts and
    ends at rest.
    """
    u = np.clip(np.asarray(u, dtype=np.float64), 0.0, 1.0)
    return u**3 * (10.0 - 15.0 * u + 6.0 * u**2)


def _rotation(angle: NDArray[np.float64], m: int) -> NDArray[np.float64]:
    """Rotations by ``angle`` in the (x, y) plane, shape ``angle.shape + (m, m)``."""
    r = np.broadcast_to(np.eye(m), angle.shape + (m, m)).copy()
    c, s = np.cos(angle), np.sin(angle)
    r[..., 0, 0], r[..., 0, 1] = c, -s
    r[..., 1, 0], r[..., 1, 1] = s, c
    return r


def rotating_stiffness_profile(
    t: ArrayLike,
    *,
    eigenvalues: ArrayLike = DEFAULT_EIGENVALUES,
    angle: float = np.pi / 2,
) -> NDArray[np.float64]:
    """The paper's stiffness profile :math:`K(t) = R(\\phi(t))^T K_0 R(\\phi(t))`.

    :math:`K_0 = \\mathrm{diag}(\\lambda_1, \\lambda_2, ...)` has its major axis
    along x (horizontally aligned). The angle follows a minimum-jerk profile
    :math:`\\phi(t) = \\phi_{end}\\, s((t - t_0) / (t_{end} - t_0))` from 0 to
    ``angle``, so with the default 90 degrees the ellipsoid ends vertically
    aligned. The rotation is about the z axis for ``m = 3``.

    Parameters
    ----------
    t : array_like, shape (T,)
        Strictly increasing times.
    eigenvalues : array_like, shape (m,)
        Positive stiffness eigenvalues, ``m >= 2``.
    angle : float
        Total rotation in radians.

    Returns
    -------
    ndarray, shape (T, m, m)
    """
    t = np.asarray(t, dtype=np.float64)
    lam = np.asarray(eigenvalues, dtype=np.float64)
    if lam.ndim != 1 or lam.size < 2 or not np.all(np.isfinite(lam)) or np.any(lam <= 0):
        raise ValueError(
            f"eigenvalues must be a 1-d sequence of >= 2 positive numbers; found {eigenvalues!r}"
        )
    if t.ndim != 1 or t.size < 2 or np.any(np.diff(t) <= 0):
        raise ValueError("t must be a strictly increasing 1-d array of >= 2 times")
    phi = angle * minimum_jerk((t - t[0]) / (t[-1] - t[0]))
    r = _rotation(phi, lam.size)
    k = np.swapaxes(r, -1, -2) @ np.diag(lam) @ r
    return 0.5 * (k + np.swapaxes(k, -1, -2))


#: Default external force of the demonstration: smooth band-limited noise,
#: 10 N RMS per axis, 8 sinusoids per axis between 0.2 and 2 Hz
#: (:class:`spd_envs.forces.SmoothRandomForce`), drawn from ``seed``.
DEFAULT_FORCE = "random"


def rotating_stiffness(
    *,
    n_samples: int = 400,
    dt: float = 0.01,
    eigenvalues: ArrayLike = DEFAULT_EIGENVALUES,
    angle: float = np.pi / 2,
    seed: int | None = 0,
    force: ForceLike = DEFAULT_FORCE,
    env_kwargs: dict[str, Any] | None = None,
) -> Demonstration:
    """The paper's demonstration: a stiffness ellipsoid rotating by 90 degrees.

    The stiffness profile :math:`K_k` (:func:`rotating_stiffness_profile`) is
    played on the mass-spring-damper (:class:`~spd_envs.MassSpringDamperEnv`),
    which starts at rest at its rest position while the external forces excite
    it, as in Section IV of the paper; the record holds, per sample ``k``, the
    time :math:`t_k = k\\, dt`, the stiffness :math:`K_k` held over
    :math:`[t_k, t_{k+1})`, and the position, velocity and external force of
    the mass at :math:`t_k`.

    Defaults: 400 samples at ``dt = 0.01`` s (3.99 s), eigenvalues 400 and
    100 N/m, a minimum-jerk rotation from horizontal to vertical alignment,
    unit mass with critical damping (tied to the stiffness), the smooth random
    force of :data:`DEFAULT_FORCE` drawn with ``seed = 0``.

    Parameters
    ----------
    n_samples : int
        Number of samples T (>= 3); also the number of environment steps.
    dt : float
        Sample period in seconds; times are ``dt * arange(T)``.
    eigenvalues, angle
        See :func:`rotating_stiffness_profile`.
    seed : int or None
        Seed of the environment (the random force draws); None is not
        reproducible.
    force : str, ForceProfile, callable or array_like
        External force, as the environment's ``force`` argument
        (:func:`spd_envs.forces.make_force`).
    env_kwargs : dict, optional
        Further :class:`~spd_envs.MassSpringDamperEnv` arguments (``mass``,
        ``damping``, ``damping_ratio``, ``rest_position``...). The stiffness
        bounds default to ``[min(10, min eigenvalue), max(1000, max eigenvalue)]``.

    Returns
    -------
    Demonstration
        With ``positions``, ``velocities`` and ``forces`` of shape ``(T, m)``.
    """
    from spd_envs.mass_spring_damper.env import (
        DEFAULT_MAX_STIFFNESS,
        DEFAULT_MIN_STIFFNESS,
        MassSpringDamperEnv,
    )

    n_samples = positive_int(n_samples, "n_samples", minimum=3)
    dt = positive_float(dt, "dt")
    t = dt * np.arange(int(n_samples))
    X = rotating_stiffness_profile(t, eigenvalues=eigenvalues, angle=angle)
    lam = np.asarray(eigenvalues, dtype=np.float64)
    kwargs: dict[str, Any] = {
        "min_stiffness": min(DEFAULT_MIN_STIFFNESS, float(lam.min())),
        "max_stiffness": max(DEFAULT_MAX_STIFFNESS, float(lam.max())),
    }
    kwargs.update(env_kwargs or {})
    for reserved in ("dim", "dt", "horizon", "force", "reference", "render_mode"):
        if reserved in kwargs:
            raise ValueError(
                f"env_kwargs must not set {reserved!r}; it is fixed by the demonstration's "
                "own arguments"
            )
    env = MassSpringDamperEnv(
        dim=lam.size, dt=float(dt), horizon=int(n_samples), force=force, **kwargs
    )
    obs, _ = env.reset(seed=seed)
    m = lam.size
    states = np.empty((int(n_samples), obs.size))
    for k in range(int(n_samples)):
        states[k] = obs
        obs, *_ = env.step(X[k])
    return Demonstration(
        t=t,
        X=X,
        positions=states[:, :m],
        velocities=states[:, m : 2 * m],
        forces=states[:, 2 * m : 3 * m],
        meta={
            "source": "rotating_stiffness",
            "angle": float(angle),
            "eigenvalues": lam.tolist(),
            "seed": seed,
            "force": repr(env.force),
            "mass": env.mass,
            "damping": "tied" if kwargs.get("damping") is None else "fixed",
            "damping_ratio": env.damping_ratio,
        },
    )
