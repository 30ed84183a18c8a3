"""Tests of the similarity blend: the similarity map, the blend, generalization, the contract."""

import numpy as np
import pytest
from blend_curves import BASE, GOAL, U, demo_of, rotation
from hypothesis import given
from hypothesis import strategies as st

import methods
from methods.blends.similarity import SimilarityBlend, similarity
from spd_envs.manifold import is_spd, log_euclidean, random_spd

vectors = st.lists(st.floats(-3, 3), min_size=4, max_size=4).map(np.array).filter(
    lambda v: np.linalg.norm(v) > 1e-2)


@given(vectors, vectors)
def test_similarity_maps_a_onto_b_and_is_a_scaled_rotation(a, b):
    A = similarity(a, b)
    np.testing.assert_allclose(A @ a, b, atol=1e-9 * (1 + np.linalg.norm(b)))
    k = np.linalg.norm(b) / np.linalg.norm(a)
    np.testing.assert_allclose(A.T @ A, k**2 * np.eye(4), atol=1e-9 * (1 + k**2))
    assert np.linalg.det(A) > 0


def test_similarity_of_opposite_vectors_and_zero_target():
    a = np.array([1.0, 0.0, 0.0])
    A = similarity(a, -2 * a)
    np.testing.assert_allclose(A @ a, -2 * a, atol=1e-12)
    np.testing.assert_allclose(A.T @ A, 4 * np.eye(3), atol=1e-12)
    assert np.all(similarity(a, np.zeros(3)) == 0)
    with pytest.raises(ValueError, match="nonzero"):
        similarity(np.zeros(3), a)


def test_registered():
    assert "similarity-blend" in methods.available()
    assert isinstance(methods.make("similarity-blend"), SimilarityBlend)
    assert methods.label("similarity-blend") == "Similarity blend"


def test_recovers_a_skill_that_is_a_rotated_and_scaled_copy():
    # every demonstration is one planar curve rotated in its plane and scaled about the
    # goal, and so is the test: the rotation between the starts is that rotation
    planar = BASE * np.array([1.0, 1.0, 0.0])
    demos = [demo_of(planar @ (k * rotation(a)).T)
             for a, k in [(0.0, 1.0), (0.4, 1.3), (-0.5, 0.8)]]
    test = demo_of(planar @ (1.1 * rotation(0.2)).T)
    model = SimilarityBlend().fit(demos)
    X = model.reproduce(test.t, start=test.X[0])
    assert np.max(log_euclidean(X, test.X)) < 1e-8
    mean = methods.StartConditionedMean(shrinkage=1e6).fit(demos)
    err_mean = np.mean(log_euclidean(mean.reproduce(test.t, start=test.X[0]), test.X))
    assert err_mean > 1e-3


def test_weights_follow_the_start_direction():
    demos = [demo_of(BASE @ rotation(a).T) for a in (0.0, 1.0, 2.0)]
    model = SimilarityBlend(bandwidth=0.3).fit(demos)
    y0 = rotation(0.1) @ BASE[0]
    w = model.weights(y0)
    starts = np.stack([rotation(a) @ BASE[0] for a in (0.0, 1.0, 2.0)])
    angles = np.arccos(starts @ y0 / (np.linalg.norm(starts, axis=1) * np.linalg.norm(y0)))
    ref = np.exp(-0.5 * (angles / 0.3) ** 2)
    np.testing.assert_allclose(w, ref / ref.sum(), rtol=1e-6)
    flat = SimilarityBlend(bandwidth=1e6).fit(demos).weights(y0)
    np.testing.assert_allclose(flat, np.full(3, 1 / 3), rtol=1e-9)


def test_starts_at_the_start_ends_at_the_goal_and_is_spd():
    demos = [demo_of(BASE @ rotation(a).T) for a in (0.0, 0.5, -0.7)]
    model = methods.make("similarity-blend").fit(demos)
    for x0 in list(random_spd(2, 15, rng=8, cond=10.0, scale=5.0)) + [model.goal_]:
        X = model.reproduce(np.linspace(0, 3.0, 200), start=x0)
        assert np.all(is_spd(X))
        np.testing.assert_allclose(X[0], x0, rtol=1e-9, atol=1e-12)
        assert log_euclidean(X[-1], model.goal_) < 1e-10


def test_new_goal_online_and_save_load(tmp_path):
    demos = [demo_of(BASE @ rotation(a).T) for a in (0.0, 0.5, -0.7)]
    model = SimilarityBlend(bandwidth=0.5).fit(demos)
    x0 = random_spd(2, rng=3, cond=4.0, scale=4.0)
    new_goal = random_spd(2, rng=4, cond=2.0, scale=3.0)
    X = model.reproduce(U * 3.0, start=x0, goal=new_goal)
    assert log_euclidean(X[-1], new_goal) < 1e-10
    model.reset(dt=U[1] * 3.0, start=x0, goal=new_goal)
    online = np.stack([model.act() for _ in U])
    np.testing.assert_allclose(online, X, rtol=1e-9, atol=1e-12)
    path = tmp_path / "blend.npz"
    model.save(path)
    loaded = methods.load(path)
    assert isinstance(loaded, SimilarityBlend) and loaded.bandwidth == 0.5
    np.testing.assert_allclose(loaded.reproduce(U * 3.0, start=x0, goal=new_goal), X)


def test_bad_input_names_the_argument():
    demos = [demo_of(BASE @ rotation(a).T) for a in (0.0, 0.5)]
    with pytest.raises(ValueError, match="bandwidth"):
        SimilarityBlend(bandwidth=0.0).fit(demos)
    with pytest.raises(ValueError, match="n_phase"):
        SimilarityBlend(n_phase=1).fit(demos)
    with pytest.raises(ValueError, match=r"demos\[1\] starts at"):
        SimilarityBlend().fit([demo_of(BASE), demo_of(0 * BASE)])
    with pytest.raises(methods.GoalSwitchingNotSupported, match="goal_switch"):
        SimilarityBlend().fit(demos).reproduce(goal_switch=(1.0, GOAL))
