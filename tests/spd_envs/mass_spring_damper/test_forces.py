"""Tests of spd_envs.forces: the external force profiles."""

import math

import numpy as np
import pytest

from spd_envs import MassSpringDamperEnv
from spd_envs.mass_spring_damper.forces import (
    ArrayForce,
    CallableForce,
    NoForce,
    PulseForce,
    SinusoidForce,
    SmoothRandomForce,
    make_force,
)

TIMES = 0.01 * np.arange(401)


def test_smooth_random_force_statistics_and_smoothness():
    profile = SmoothRandomForce(amplitude=10.0)
    rng = np.random.default_rng(0)
    long_times = 0.01 * np.arange(20001)  # 200 s: many periods of the slowest component
    draws = np.stack([profile.sample(rng, long_times, 2) for _ in range(20)])
    rms = np.sqrt(np.mean(draws**2))
    assert 8.0 < rms < 12.0  # expected RMS 10 N per axis
    # band-limited below 2 Hz: the step-to-step change is at most 2 pi 2 Hz dt times the peak
    steps = np.abs(np.diff(draws, axis=1)).max()
    assert steps <= 2 * math.pi * 2.0 * 0.01 * np.abs(draws).max() + 1e-12
    spectrum = np.abs(np.fft.rfft(draws[:, :, 0], axis=1)).mean(axis=0)
    freq = np.fft.rfftfreq(long_times.size, 0.01)
    assert spectrum[freq > 2.5].max() < 0.05 * spectrum.max()


def test_smooth_random_force_is_seeded():
    a = SmoothRandomForce().sample(np.random.default_rng(5), TIMES, 3)
    b = SmoothRandomForce().sample(np.random.default_rng(5), TIMES, 3)
    assert a.shape == (401, 3) and np.array_equal(a, b)


def test_smooth_random_force_is_the_sum_of_its_drawn_sinusoids():
    # f_d(t) = A sum_j c_dj sin(2 pi f_dj t + phi_dj), with the draws replayed from the
    # same generator in the documented order: amplitudes, frequencies, phases
    profile = SmoothRandomForce(amplitude=3.0, n_components=4)
    f = profile.sample(np.random.default_rng(7), TIMES, 2)
    rng = np.random.default_rng(7)
    c = rng.normal(0.0, math.sqrt(2.0 / 4), (2, 4))
    freq = rng.uniform(0.2, 2.0, (2, 4))
    phase = rng.uniform(0.0, 2.0 * math.pi, (2, 4))
    expected = np.zeros((TIMES.size, 2))
    for d in range(2):
        for j in range(4):
            expected[:, d] += c[d, j] * np.sin(2.0 * math.pi * freq[d, j] * TIMES + phase[d, j])
    np.testing.assert_allclose(f, 3.0 * expected, rtol=1e-12, atol=1e-12)


def test_pulses():
    profile = PulseForce(amplitude=20.0, width=0.1, times=[0.5, 2.0], directions=[[1, 0], [0, 2]])
    f = profile.sample(np.random.default_rng(0), TIMES, 2)
    assert np.isclose(f[55, 0], 20.0) and f[55, 1] == 0.0  # peak of the first half-sine
    assert np.isclose(f[205, 1], 20.0)
    active = TIMES[np.linalg.norm(f, axis=1) > 0]
    inside = ((active >= 0.5) & (active <= 0.6 + 1e-9)) | ((active >= 2.0) & (active <= 2.1 + 1e-9))
    assert inside.all() and 18 <= active.size <= 20
    default = PulseForce().sample(np.random.default_rng(1), TIMES, 2)
    peaks = np.linalg.norm(default, axis=1)
    assert np.isclose(peaks.max(), 20.0, rtol=1e-3) and np.count_nonzero(peaks) > 0
    with pytest.raises(ValueError, match="directions"):
        PulseForce(directions=np.ones((3, 2))).validate(2, 401)


def test_sinusoid_default_is_circular():
    f = SinusoidForce().sample(np.random.default_rng(0), TIMES, 2)
    assert np.allclose(np.linalg.norm(f, axis=1), 10.0)
    assert np.allclose(f[:, 0], 10.0 * np.sin(math.pi * TIMES))
    with pytest.raises(ValueError, match="frequency"):
        SinusoidForce(frequency=[1.0, 2.0, 3.0]).validate(2, 401)


def test_callable_and_array_forces():
    f = CallableForce(lambda t: [t, -t]).sample(np.random.default_rng(0), TIMES, 2)
    assert np.allclose(f[:, 0], TIMES) and np.allclose(f[:, 1], -TIMES)
    with pytest.raises(ValueError, match="at t=0"):
        CallableForce(lambda t: [t]).sample(np.random.default_rng(0), TIMES, 2)
    values = np.arange(800.0).reshape(400, 2)
    replay = ArrayForce(values).sample(np.random.default_rng(0), TIMES, 2)
    assert np.array_equal(replay[:400], values) and np.array_equal(replay[400], values[-1])
    with pytest.raises(ValueError, match="columns"):
        ArrayForce(values).validate(3, 401)
    with pytest.raises(ValueError, match="finite"):
        ArrayForce([[np.nan, 0.0]])


def test_make_force():
    assert isinstance(make_force("random"), SmoothRandomForce)
    assert isinstance(make_force("pulses"), PulseForce)
    assert isinstance(make_force("sinusoid"), SinusoidForce)
    assert isinstance(make_force("none"), NoForce) and isinstance(make_force(None), NoForce)
    assert isinstance(make_force(np.sin), CallableForce)
    assert isinstance(make_force(np.zeros((5, 2))), ArrayForce)
    with pytest.raises(ValueError, match="one of"):
        make_force("wind")


@pytest.mark.parametrize("force", ["random", "pulses", "sinusoid", "none"])
def test_every_named_profile_drives_the_env(force):
    env = MassSpringDamperEnv(force=force)
    obs, _ = env.reset(seed=0)
    assert np.array_equal(obs[4:6], env.forces[0])
    for _ in range(400):
        obs, *_ = env.step(np.diag([300.0, 100.0]))
    assert np.all(np.isfinite(obs))
    moved = np.abs(obs[:2]).max() > 0 or force == "none"
    assert moved


@pytest.mark.parametrize("profile", [SmoothRandomForce(), PulseForce()])
def test_sample_many_draws_each_episode_from_its_own_generator(profile):
    times = 0.01 * np.arange(101)
    many = profile.sample_many([np.random.default_rng(s) for s in (3, 4, 5)], times, 2)
    one_by_one = [profile.sample(np.random.default_rng(s), times, 2) for s in (3, 4, 5)]
    assert many.shape == (3, 101, 2)
    np.testing.assert_allclose(many, np.stack(one_by_one), rtol=1e-13, atol=1e-12)
