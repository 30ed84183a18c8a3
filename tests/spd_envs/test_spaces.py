"""Tests of spd_envs.spaces: membership, errors, sampling, Gymnasium space utilities."""

import math

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.spaces import Box
from gymnasium.spaces import utils as space_utils
from gymnasium.vector.utils import batch_space, concatenate, create_empty_array, iterate
from hypothesis import given, settings
from hypothesis import strategies as st

import spd_envs  # noqa: F401  (registers the environment ids)
from spd_envs import SPDSpace
from spd_envs.manifold import random_spd
from spd_envs.spaces import SPDBatchSpace

PROFILE = settings(derandomize=True, deadline=None, max_examples=60)


def rotation(theta):
    c, s = math.cos(theta), math.sin(theta)
    return np.array([[c, -s], [s, c]])


@pytest.mark.parametrize("m", [1, 2, 3, 4])
def test_samples_are_members_with_bounded_eigenvalues(m):
    space = SPDSpace(m, 10.0, 1000.0, seed=0)
    for _ in range(50):
        x = space.sample()
        assert x.shape == (m, m) and x.dtype == np.float64
        assert space.contains(x)
        w = np.linalg.eigvalsh(x)
        assert np.all(w >= 10.0 * (1 - 1e-9)) and np.all(w <= 1000.0 * (1 + 1e-9))


def test_sample_eigenvalues_are_log_uniform_and_seeded():
    space = SPDSpace(2, 1.0, 100.0, seed=3)
    logs = np.log(np.concatenate([np.linalg.eigvalsh(space.sample()) for _ in range(2000)]))
    # log-uniform on [0, log 100]: mean log 100 / 2, variance (log 100)^2 / 12
    assert abs(logs.mean() - math.log(100) / 2) < 0.05
    assert abs(logs.var() - math.log(100) ** 2 / 12) < 0.1
    a, b = SPDSpace(3, 1.0, 10.0, seed=7), SPDSpace(3, 1.0, 10.0, seed=7)
    assert all(np.array_equal(a.sample(), b.sample()) for _ in range(5))


def test_sample_orientation_is_not_axis_aligned():
    space = SPDSpace(2, 1.0, 100.0, seed=0)
    off = [abs(space.sample()[0, 1]) for _ in range(20)]
    assert max(off) > 1.0


@pytest.mark.parametrize(
    "x, words",
    [
        (np.eye(3) * 50, "shape"),
        (np.array([[50.0, np.nan], [np.nan, 50.0]]), "finite"),
        (np.array([[50.0, 1.0], [2.0, 50.0]]), "symmetric"),
        (np.array([[50.0, 0.0], [0.0, -2.0]]), "positive definite"),
        (np.diag([5.0, 50.0]), r"eigenvalues in \[10, 1000\]; found eigenvalue 5"),
        (np.diag([50.0, 2000.0]), "found eigenvalue 2000"),
        ("not a matrix", "real"),
    ],
)
def test_invalid_elements_are_rejected_with_the_reason(x, words):
    space = SPDSpace(2, 10.0, 1000.0)
    assert not space.contains(x)
    with pytest.raises(ValueError, match=words):
        space.check(x)
    with pytest.raises(ValueError, match=words):
        space.eig_lists(x)


def test_bounds_are_inclusive_up_to_round_off():
    space = SPDSpace(2, 10.0, 1000.0)
    r = rotation(0.3)
    assert space.contains(r @ np.diag([10.0, 1000.0]) @ r.T)
    assert not space.contains(np.diag([10.0, 1000.0 * (1 + 1e-6)]))


@pytest.mark.parametrize(
    "args",
    [(0, 1.0, 2.0), (2, 0.0, 2.0), (2, 3.0, 2.0), (2, 1.0, np.inf), (2.5, 1.0, 2.0),
     (2, "1", 2.0), (True, 1.0, 2.0), (2, 1.0, None)],
)
def test_invalid_constructor_arguments(args):
    with pytest.raises(ValueError, match="m must|min_eig must|max_eig must"):
        SPDSpace(*args)


@given(
    theta=st.floats(-4.0, 4.0),
    lo=st.floats(10.0, 1000.0),
    hi=st.floats(10.0, 1000.0),
)
@PROFILE
def test_closed_form_2x2_matches_eigh(theta, lo, hi):
    space = SPDSpace(2, 10.0, 1000.0)
    r = rotation(theta)
    x = r @ np.diag([lo, hi]) @ r.T
    x = 0.5 * (x + x.T)
    w, vecs = space.eig_lists(x)
    ref = np.linalg.eigvalsh(x)
    assert np.allclose(w, ref, rtol=1e-12, atol=1e-10)
    u = np.array(vecs)
    assert np.allclose(u @ u.T, np.eye(2), atol=1e-14)
    assert np.allclose((u.T * w) @ u, x, rtol=1e-12, atol=1e-10)


def test_closed_form_isotropic_matrix():
    w, vecs = SPDSpace(2, 1.0, 10.0).eig_lists(3.0 * np.eye(2))
    assert w == [3.0, 3.0]
    assert np.allclose(np.abs(np.array(vecs)), np.eye(2)[::-1])


def test_project_is_the_frobenius_projection():
    space = SPDSpace(2, 10.0, 1000.0, seed=1)
    rng = np.random.default_rng(0)
    for _ in range(20):
        x = rng.normal(0.0, 800.0, (2, 2))
        p = space.project(x)
        assert space.contains(p)
        assert np.allclose(space.project(p), p)
        # no member of the space is closer to x than its projection
        others = [space.sample() for _ in range(50)]
        assert np.linalg.norm(x - p) <= min(np.linalg.norm(x - y) for y in others) + 1e-9
    with pytest.raises(ValueError, match="finite"):
        space.project(np.full((2, 2), np.nan))


@pytest.mark.parametrize("m", [1, 2, 3])
def test_flatten_utilities(m):
    space = SPDSpace(m, 2.0, 50.0, seed=0)
    n = m * (m + 1) // 2
    assert space_utils.flatdim(space) == n
    flat_space = space_utils.flatten_space(space)
    assert isinstance(flat_space, Box) and flat_space.shape == (n,)
    for _ in range(20):
        x = space.sample()
        v = space_utils.flatten(space, x)
        assert v.shape == (n,)
        assert np.isclose(np.linalg.norm(v), np.linalg.norm(x))  # Mandel keeps the norm
        assert flat_space.contains(v)
        assert np.allclose(space_utils.unflatten(space, v), x)
    with pytest.raises(ValueError, match="Mandel vector"):
        space_utils.unflatten(space, np.zeros(n + 1))


def test_flatten_space_bounds_are_tight():
    space = SPDSpace(2, 10.0, 1000.0)
    box = space_utils.flatten_space(space)
    r = rotation(math.pi / 4)
    x = r @ np.diag([10.0, 1000.0]) @ r.T  # off-diagonal (1000 - 10) / 2, the bound
    v = space_utils.flatten(space, x)
    assert np.isclose(abs(v[2]), box.high[2])


def test_batch_space_is_one_array_of_matrices():
    space = SPDSpace(2, 1.0, 10.0, seed=0)
    batched = batch_space(space, 4)
    assert isinstance(batched, SPDBatchSpace) and batched.shape == (4, 2, 2)
    assert batched.space == space and batched == batch_space(SPDSpace(2, 1.0, 10.0), 4)
    sample = batched.sample()
    assert sample.shape == (4, 2, 2) and batched.contains(sample)
    assert all(space.contains(x) for x in iterate(batched, sample))
    assert [np.array_equal(a, b) for a, b in zip(iterate(batched, sample), sample)] == [True] * 4
    assert not batched.contains(sample[:3])  # wrong batch size
    bad = sample.copy()
    bad[2] = np.diag([0.5, 5.0])  # one eigenvalue below the bound
    assert not batched.contains(bad)
    with pytest.raises(ValueError, match=r"actions\[2\] must have eigenvalues in \[1, 10\]"):
        batched.check(bad)
    with pytest.raises(ValueError, match=r"shape \(4, 2, 2\); found shape \(3, 2, 2\)"):
        batched.check(sample[:3])
    assert not batched.contains(sample.astype(complex))
    assert repr(batched) == "SPDBatchSpace(SPDSpace(2, min_eig=1, max_eig=10), n=4)"
    assert space_utils.flatten(batched, sample).shape == (12,) == (space_utils.flatdim(batched),)
    with pytest.raises(TypeError, match="space must be an SPDSpace; found Box"):
        SPDBatchSpace(Box(0, 1, (2, 2)), 3)


def test_batch_sample_is_reproducible_from_the_seed():
    a = batch_space(SPDSpace(3, 1.0, 10.0, seed=5), 6)
    b = batch_space(SPDSpace(3, 1.0, 10.0, seed=5), 6)
    assert np.array_equal(a.sample(), b.sample())
    a.seed(1)
    b.seed(1)
    assert np.array_equal(a.sample(), b.sample())


def test_concatenate_and_empty_array_stack_matrices():
    space = SPDSpace(2, 1.0, 10.0, seed=0)
    items = [space.sample() for _ in range(3)]
    out = create_empty_array(space, 3)
    assert out.shape == (3, 2, 2)
    assert np.array_equal(concatenate(space, items, out), np.stack(items))


def test_vector_envs_batch_their_action_space():
    for mode in ("vector_entry_point", "sync"):
        envs = gym.make_vec("spd_envs/MassSpringDamper-v0", num_envs=3, vectorization_mode=mode)
        assert isinstance(envs.single_action_space, SPDSpace)
        assert envs.action_space == batch_space(envs.single_action_space, 3)
        envs.action_space.seed(0)
        actions = envs.action_space.sample()
        assert actions.shape == (3, 2, 2)
        envs.reset(seed=0)
        _, reward, _, _, _ = envs.step(actions)
        assert reward.shape == (3,)
        envs.close()


def test_jsonable_equality_and_repr():
    space = SPDSpace(3, 1.0, 10.0, seed=0)
    samples = [space.sample() for _ in range(3)]
    back = space.from_jsonable(space.to_jsonable(samples))
    assert all(np.array_equal(a, b) for a, b in zip(samples, back))
    assert space == SPDSpace(3, 1.0, 10.0)
    assert space != SPDSpace(3, 1.0, 11.0)
    assert repr(space) == "SPDSpace(3, min_eig=1, max_eig=10)"
    with pytest.raises(ValueError, match="mask"):
        space.sample(mask=np.ones(3))


def test_contains_agrees_with_random_spd_within_bounds():
    space = SPDSpace(3, 1.0, 100.0)
    x = random_spd(3, (10,), rng=0, cond=50.0, scale=1.5)
    assert all(space.contains(xi) for xi in x)
    assert not space.contains(random_spd(3, rng=0, cond=200.0, scale=1.0))


def test_eig_lists_for_three_by_three():
    space = SPDSpace(3, 1.0, 100.0, seed=2)
    x = space.sample()
    w, vecs = space.eig_lists(x)
    assert np.allclose(w, np.linalg.eigvalsh(x), rtol=1e-13)
    u = np.array(vecs)
    assert np.allclose((u.T * w) @ u, x, rtol=1e-12)
    bad = x.copy()
    bad[0, 2] += 1.0
    with pytest.raises(ValueError, match="symmetric"):
        space.eig_lists(bad)
    with pytest.raises(ValueError, match="eigenvalues in"):
        space.eig_lists(200.0 * np.eye(3))


def test_complex_matrices_are_not_in_the_space():
    space = SPDSpace(2, 10.0, 1000.0)
    z = np.array([[100.0, 1j], [-1j, 100.0]])
    assert not space.contains(z)
    assert not space.contains(100.0 * np.eye(2) + 0j)
    with pytest.raises(ValueError, match="must be an array of real numbers"):
        space.check(z)
    with pytest.raises(ValueError, match="must be an array of real numbers"):
        space.project(z)


@given(st.integers(0, 2**31 - 1))
@settings(max_examples=20)
def test_eig_lists_closed_form_matches_eigh(seed):
    space = SPDSpace(2, 10.0, 1000.0, seed=seed)
    x = space.sample()
    w, vecs = space.eig_lists(x)
    ref_w, ref_v = np.linalg.eigh(x)
    np.testing.assert_allclose(w, ref_w, rtol=1e-13)
    for u, ref in zip(vecs, ref_v.T):
        assert abs(abs(np.dot(u, ref)) - 1.0) < 1e-12


@pytest.mark.parametrize("huge", [1e308, -1e308, np.finfo(float).max])
def test_entries_near_the_largest_float_are_not_contained(huge):
    # before: (K + K^T) / 2 overflowed to inf, eigh gave NaN, and NaN passed the bounds
    space = SPDSpace(2, 10.0, 1000.0)
    action = np.diag([huge, huge])
    assert not space.contains(action)
    with pytest.raises(ValueError, match="action must"):
        space.check(action)


@pytest.mark.parametrize("text", [np.array([["100", "0"], ["0", "100"]]),
                                  np.array([[b"100", b"0"], [b"0", b"100"]]),
                                  [["100", "0"], ["0", "100"]]])
def test_numeric_strings_are_refused(text):
    space = SPDSpace(2, 10.0, 1000.0)
    assert not space.contains(text)
    with pytest.raises(ValueError, match="found (strings|bytes)"):
        space.check(text)
