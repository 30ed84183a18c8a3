"""External force profiles that excite the mass-spring-damper.

A profile gives the force at the control instants ``t_k = k dt`` of an
episode, drawn once at ``reset`` from the environment's generator (so the
same seed gives the same forces). The environment holds ``f(t_k)`` over the
step ``[t_k, t_k + dt)`` (zero-order hold, as the stiffness).

The paper excites the system with unspecified "external forces"; the default
here is :class:`SmoothRandomForce`, since the paper gives no force profile.
"""

from __future__ import annotations

import math
from typing import Callable, Union

import numpy as np
from numpy.typing import ArrayLike, NDArray

from spd_envs._validation import positive_float, positive_int

__all__ = [
    "ForceProfile",
    "SmoothRandomForce",
    "PulseForce",
    "SinusoidForce",
    "NoForce",
    "CallableForce",
    "ArrayForce",
    "make_force",
    "ForceLike",
]


class ForceProfile:
    """Base class: ``sample(rng, times, dim)`` returns the forces at ``times``."""

    def sample(
        self, rng: np.random.Generator, times: NDArray[np.float64], dim: int
    ) -> NDArray[np.float64]:
        """Forces at ``times``, shape ``(len(times), dim)``, in newtons.

        Parameters
        ----------
        rng : numpy.random.Generator
            Source of every random draw.
        times : ndarray, shape (T,)
            Control instants ``k dt`` of one episode, ``k = 0..horizon``.
        dim : int
            Degrees of freedom m.
        """
        raise NotImplementedError

    def sample_many(
        self, rngs: list[np.random.Generator], times: NDArray[np.float64], dim: int
    ) -> NDArray[np.float64]:
        """:meth:`sample` for several episodes, one generator each: shape ``(K, T, dim)``.

        Each episode draws from its own generator exactly as :meth:`sample` does, so a
        vectorized environment gets the forces of its single environments.
        """
        return np.stack([np.asarray(self.sample(r, times, dim), dtype=np.float64)
                         for r in rngs])

    def validate(self, dim: int, n_times: int) -> None:
        """Raise ``ValueError`` if the profile cannot serve ``dim`` DoF and ``n_times`` instants."""

    def __repr__(self) -> str:
        params = ", ".join(f"{k}={v!r}" for k, v in vars(self).items())
        return f"{type(self).__name__}({params})"


class SmoothRandomForce(ForceProfile):
    """Band-limited random force, a sum of random sinusoids per axis (the default).

    .. math:: f_i(t) = A \\sum_{j=1}^{J} a_{ij} \\sin(2 \\pi \\nu_{ij} t + \\varphi_{ij}),
              \\quad a_{ij} \\sim \\mathcal{N}(0, 2 / J),\\
              \\nu_{ij} \\sim U(\\nu_{min}, \\nu_{max}),\\ \\varphi_{ij} \\sim U(0, 2\\pi)

    so that each axis has an expected mean square of :math:`A^2` (RMS ``A``),
    is infinitely smooth and has no content above ``max_frequency``.

    Parameters
    ----------
    amplitude : float
        RMS force per axis ``A`` in N (default 10 N: about 10 cm of deflection
        on a 100 N/m axis).
    n_components : int
        Number of sinusoids ``J`` per axis (default 8).
    min_frequency, max_frequency : float
        Frequency band in Hz (default 0.2 to 2 Hz, below the natural
        frequencies 1.6 to 5 Hz of the 100 and 1000 N/m unit-mass axes).
    """

    def __init__(
        self,
        amplitude: float = 10.0,
        n_components: int = 8,
        min_frequency: float = 0.2,
        max_frequency: float = 2.0,
    ) -> None:
        self.amplitude = amplitude
        self.n_components = n_components
        self.min_frequency = min_frequency
        self.max_frequency = max_frequency

    def validate(self, dim: int, n_times: int) -> None:
        positive_float(self.amplitude, "amplitude")
        positive_int(self.n_components, "n_components")
        positive_float(self.min_frequency, "min_frequency")
        positive_float(self.max_frequency, "max_frequency")
        if self.min_frequency > self.max_frequency:
            raise ValueError(
                f"min_frequency must be <= max_frequency; found {self.min_frequency!r} > "
                f"{self.max_frequency!r}"
            )

    def sample(
        self, rng: np.random.Generator, times: NDArray[np.float64], dim: int
    ) -> NDArray[np.float64]:
        return self.sample_many([rng], times, dim)[0]

    def sample_many(
        self, rngs: list[np.random.Generator], times: NDArray[np.float64], dim: int
    ) -> NDArray[np.float64]:
        j = int(self.n_components)
        draws = [
            (r.normal(0.0, math.sqrt(2.0 / j), (dim, j)),
             r.uniform(self.min_frequency, self.max_frequency, (dim, j)),
             r.uniform(0.0, 2.0 * math.pi, (dim, j)))
            for r in rngs
        ]
        coef, freq, phase = (np.stack(d) for d in zip(*draws))  # (K, dim, j) each
        # time last, so that sin runs over contiguous memory: half the cost at K = 256;
        # in place, because each temporary of this size is a fresh mmap (page faults)
        arg = np.multiply((2.0 * math.pi) * freq[..., None], times)
        arg += phase[..., None]
        np.sin(arg, out=arg)
        return self.amplitude * np.einsum("kdj,kdjt->ktd", coef, arg)


class PulseForce(ForceProfile):
    """Half-sine force pulses in random directions.

    .. math:: f(t) = A\\, u_k \\sin(\\pi (t - t_k) / w) \\quad
              \\text{for } t_k \\le t < t_k + w

    Parameters
    ----------
    amplitude : float
        Peak force ``A`` in N (default 20 N).
    width : float
        Pulse duration ``w`` in s (default 0.1 s).
    n_pulses : int
        Number of pulses, centred in ``n_pulses`` equal slices of the episode
        (default 4); ignored when ``times`` is given.
    times : array_like, optional
        Start times ``t_k`` in s.
    directions : array_like, shape (n_pulses, m), optional
        Pulse directions (normalized); uniformly random unit vectors by
        default, drawn from the environment's generator.
    """

    def __init__(
        self,
        amplitude: float = 20.0,
        width: float = 0.1,
        n_pulses: int = 4,
        times: ArrayLike | None = None,
        directions: ArrayLike | None = None,
    ) -> None:
        self.amplitude = amplitude
        self.width = width
        self.n_pulses = n_pulses
        self.times = times
        self.directions = directions

    def _starts(self, times: NDArray[np.float64]) -> NDArray[np.float64]:
        if self.times is not None:
            return np.atleast_1d(np.asarray(self.times, dtype=np.float64))
        end = float(times[-1])
        n = int(self.n_pulses)
        return (np.arange(n) + 0.5) * end / n - 0.5 * float(self.width)

    def validate(self, dim: int, n_times: int) -> None:
        positive_float(self.amplitude, "amplitude")
        positive_float(self.width, "width")
        if self.times is None:
            positive_int(self.n_pulses, "n_pulses")
            count = int(self.n_pulses)
        else:
            starts = np.atleast_1d(np.asarray(self.times, dtype=np.float64))
            if starts.ndim != 1 or not np.all(np.isfinite(starts)):
                raise ValueError(f"times must be a 1-d array of finite times; found {self.times!r}")
            count = starts.size
        if self.directions is not None:
            d = np.asarray(self.directions, dtype=np.float64)
            if d.shape != (count, dim) or not np.all(np.isfinite(d)):
                raise ValueError(
                    f"directions must be a finite ({count}, {dim}) array, one per pulse; "
                    f"found shape {d.shape}"
                )
            if np.any(np.linalg.norm(d, axis=1) == 0):
                raise ValueError("directions must be non-zero vectors; found a zero row")

    def sample(
        self, rng: np.random.Generator, times: NDArray[np.float64], dim: int
    ) -> NDArray[np.float64]:
        starts = self._starts(times)
        if self.directions is None:
            d = rng.standard_normal((starts.size, dim))
        else:
            d = np.asarray(self.directions, dtype=np.float64)
        d = d / np.linalg.norm(d, axis=1, keepdims=True)
        phase = (times[:, None] - starts[None, :]) / float(self.width)
        inside = (phase >= 0.0) & (phase < 1.0)
        bump = np.where(inside, np.sin(np.pi * np.clip(phase, 0.0, 1.0)), 0.0)
        return self.amplitude * bump @ d


class SinusoidForce(ForceProfile):
    """Deterministic sinusoidal force per axis.

    .. math:: f_i(t) = A_i \\sin(2 \\pi \\nu_i t + \\varphi_i)

    Parameters
    ----------
    amplitude : float or array_like, shape (m,)
        Amplitude in N (default 10 N).
    frequency : float or array_like, shape (m,)
        Frequency in Hz (default 0.5 Hz).
    phase : float or array_like, shape (m,), optional
        Phase in rad; by default axis ``i`` lags by ``i pi / 2``, so that a
        2-DoF mass is pushed around a circle.
    """

    def __init__(
        self,
        amplitude: ArrayLike = 10.0,
        frequency: ArrayLike = 0.5,
        phase: ArrayLike | None = None,
    ) -> None:
        self.amplitude = amplitude
        self.frequency = frequency
        self.phase = phase

    def _params(self, dim: int) -> tuple[NDArray[np.float64], ...]:
        phase = -0.5 * np.pi * np.arange(dim) if self.phase is None else self.phase
        out = []
        for name, value in (
            ("amplitude", self.amplitude),
            ("frequency", self.frequency),
            ("phase", phase),
        ):
            arr = np.asarray(value, dtype=np.float64)
            if arr.ndim > 1 or (arr.ndim == 1 and arr.size != dim) or not np.all(np.isfinite(arr)):
                raise ValueError(
                    f"{name} must be a finite number or a ({dim},) array; found {value!r}"
                )
            out.append(np.broadcast_to(arr, (dim,)))
        return tuple(out)

    def validate(self, dim: int, n_times: int) -> None:
        amplitude, frequency, _ = self._params(dim)
        if np.any(frequency < 0) or np.any(amplitude < 0):
            raise ValueError(
                f"amplitude and frequency must be >= 0; found {self.amplitude!r}, "
                f"{self.frequency!r}"
            )

    def sample(
        self, rng: np.random.Generator, times: NDArray[np.float64], dim: int
    ) -> NDArray[np.float64]:
        amplitude, frequency, phase = self._params(dim)
        return amplitude * np.sin(2.0 * np.pi * frequency * times[:, None] + phase)


class NoForce(ForceProfile):
    """No external force: the mass stays at rest unless started elsewhere."""

    def sample(
        self, rng: np.random.Generator, times: NDArray[np.float64], dim: int
    ) -> NDArray[np.float64]:
        return np.zeros((times.size, dim))


class CallableForce(ForceProfile):
    """A user function ``fn(t) -> (m,)`` force in N, evaluated at each control instant.

    Deterministic functions give reproducible episodes; a function that draws
    random numbers must seed itself.
    """

    def __init__(self, fn: Callable[[float], ArrayLike]) -> None:
        if not callable(fn):
            raise ValueError(f"fn must be callable as fn(t) -> (m,) force; found {fn!r}")
        self.fn = fn

    def sample(
        self, rng: np.random.Generator, times: NDArray[np.float64], dim: int
    ) -> NDArray[np.float64]:
        out = np.empty((times.size, dim))
        for k, t in enumerate(times):
            value = np.asarray(self.fn(float(t)), dtype=np.float64)
            if value.shape != (dim,) or not np.all(np.isfinite(value)):
                raise ValueError(
                    f"force function must return a finite ({dim},) array; at t={t:g} it "
                    f"returned {value!r}"
                )
            out[k] = value
        return out


class ArrayForce(ForceProfile):
    """Forces given as an array, row ``k`` acting over step ``k``.

    Parameters
    ----------
    values : array_like, shape (N, m)
        Forces in N at the control instants ``k dt``; ``N`` must be at least
        the horizon. When ``N`` equals the horizon the last row is held for
        the final observation.
    """

    def __init__(self, values: ArrayLike) -> None:
        arr = np.array(values, dtype=np.float64)
        if arr.ndim != 2 or arr.shape[0] == 0:
            raise ValueError(f"force array must have shape (N, m); found shape {arr.shape}")
        if not np.all(np.isfinite(arr)):
            row = int(np.flatnonzero(~np.all(np.isfinite(arr), axis=1))[0])
            raise ValueError(f"force array must be finite; found NaN or inf in row {row}")
        arr.flags.writeable = False
        self.values = arr

    def validate(self, dim: int, n_times: int) -> None:
        n_rows, n_cols = self.values.shape
        if n_cols != dim:
            raise ValueError(
                f"force array must have {dim} columns, one per DoF; found {n_cols}"
            )
        if n_rows < n_times - 1:
            raise ValueError(
                f"force array must have at least horizon = {n_times - 1} rows, one per step; "
                f"found {n_rows} (pad it, or shorten the horizon)"
            )

    def sample(
        self, rng: np.random.Generator, times: NDArray[np.float64], dim: int
    ) -> NDArray[np.float64]:
        idx = np.minimum(np.arange(times.size), self.values.shape[0] - 1)
        return self.values[idx].copy()

    def __repr__(self) -> str:
        return f"ArrayForce(<{self.values.shape[0]} x {self.values.shape[1]} array>)"


ForceLike = Union[str, ForceProfile, Callable[[float], ArrayLike], ArrayLike, None]

_NAMED: dict[str, type[ForceProfile]] = {
    "random": SmoothRandomForce,
    "pulses": PulseForce,
    "sinusoid": SinusoidForce,
    "none": NoForce,
}


def make_force(force: ForceLike) -> ForceProfile:
    """Turn the environment's ``force`` argument into a :class:`ForceProfile`.

    Parameters
    ----------
    force : str, ForceProfile, callable, array_like or None
        ``"random"`` (:class:`SmoothRandomForce`, the default), ``"pulses"``
        (:class:`PulseForce`), ``"sinusoid"`` (:class:`SinusoidForce`),
        ``"none"`` or None (:class:`NoForce`), with their default parameters;
        a profile instance; a callable ``fn(t) -> (m,)``; or an ``(N, m)``
        array.
    """
    if force is None:
        return NoForce()
    if isinstance(force, ForceProfile):
        return force
    if isinstance(force, str):
        try:
            return _NAMED[force]()
        except KeyError:
            raise ValueError(
                f"force must be one of {sorted(_NAMED)}, a ForceProfile, a callable "
                f"fn(t) -> (m,) or an (N, m) array; found {force!r}"
            ) from None
    if callable(force):
        return CallableForce(force)
    return ArrayForce(force)
