"""Behavioural tests of methods.SPDDMP on the paper's demonstration and beyond."""

from __future__ import annotations

import copy
import warnings

import numpy as np
import pytest

import methods
from methods import SPDDMP, StepSizeWarning
from spd_envs import Demonstration
from spd_envs import manifold as mf
from spd_envs.mass_spring_damper.demos import rotating_stiffness


@pytest.fixture(scope="module")
def dmp(demo) -> SPDDMP:
    return SPDDMP().fit(demo)


def _smooth_demo(m: int, n: int = 150, seed: int = 0) -> Demonstration:
    """A smooth m x m SPD profile: a minimum-jerk geodesic between random matrices."""
    rng = np.random.default_rng(seed)
    a = mf.random_spd(m, rng=rng, cond=10.0, scale=2.0)
    b = mf.random_spd(m, rng=rng, cond=10.0, scale=2.0)
    t = 0.02 * np.arange(n)
    u = t / t[-1]
    return Demonstration(t=t, X=mf.geodesic(a, b, u**3 * (10 - 15 * u + 6 * u**2)))


def _rotated_90(x: np.ndarray) -> np.ndarray:
    r = np.array([[0.0, -1.0], [1.0, 0.0]])
    return r.T @ x @ r


# ------------------------------------------------------------------ reproduction


@pytest.mark.parametrize("whiten", [False, True])
def test_both_tangent_coordinates_reproduce_the_demonstration(demo, whiten):
    out = SPDDMP(whiten=whiten).fit(demo).reproduce()
    assert mf.log_euclidean(out, demo.X).mean() <= 1e-4


def test_whitened_and_paper_coordinates_give_the_same_profile(demo):
    # the ridge regression is equivariant under the linear whitening map
    # (docs/conventions.md, "Whitened tangent coordinates")
    paper = SPDDMP().fit(demo)
    whitened = SPDDMP(whiten=True).fit(demo)
    assert not np.allclose(paper.weights_, whitened.weights_)
    np.testing.assert_allclose(whitened.reproduce(), paper.reproduce(), rtol=1e-9)


def test_more_basis_functions_reproduce_more_accurately(demo):
    coarse = mf.log_euclidean(SPDDMP(n_basis=10).fit(demo).reproduce(), demo.X).mean()
    fine = mf.log_euclidean(SPDDMP(n_basis=60).fit(demo).reproduce(), demo.X).mean()
    assert fine < coarse / 10


@pytest.mark.parametrize("m", [2, 3, 6])
def test_any_size_is_reproduced_and_stays_spd(m):
    demo = _smooth_demo(m, seed=m)
    dmp = SPDDMP().fit(demo)
    out = dmp.reproduce()
    assert out.shape == demo.X.shape
    assert np.all(mf.is_spd(out))
    assert mf.log_euclidean(out, demo.X).mean() <= 1e-4
    goals = mf.random_spd(m, (3,), rng=m, cond=30.0)
    batch = dmp.reproduce(goal=goals)
    assert batch.shape == (3,) + demo.X.shape
    assert np.all(mf.is_spd(batch))


def test_time_offset_of_the_demonstration_is_irrelevant(demo, dmp):
    shifted = Demonstration(t=demo.t + 5.0, X=demo.X)
    out = SPDDMP().fit(shifted).reproduce()
    np.testing.assert_allclose(out, dmp.reproduce(), rtol=1e-9)


# ------------------------------------------------------------------ adaptation


def test_new_goal_is_reached(dmp):
    goals = mf.random_spd(2, (4,), rng=1, cond=4.0, scale=100.0)
    t = 0.01 * np.arange(800)
    out = dmp.reproduce(t, goal=goals)
    assert np.all(mf.log_euclidean(out[:, -1], goals) < 1e-4)
    assert np.all(mf.log_euclidean(out[:, 399], goals) < 1e-2)


def test_new_start_is_left_smoothly_and_the_goal_reached(demo, dmp):
    start = mf.random_spd(2, rng=2, cond=4.0, scale=100.0)
    out = dmp.reproduce(start=start)
    np.testing.assert_allclose(out[0], start, rtol=1e-12)
    # from rest: the first steps are small next to the demonstration's largest
    demo_step = mf.log_euclidean(demo.X[1:], demo.X[:-1]).max()
    assert mf.log_euclidean(out[1], out[0]) < demo_step
    assert mf.log_euclidean(out[1:], out[:-1]).max() < 3 * demo_step
    assert mf.log_euclidean(out[-1], dmp.goal_) < 1e-3


def test_goal_switch_at_mid_movement(demo, dmp):
    # experiment 2 of the paper: the goal rotated by 90 degrees at the middle
    new_goal = _rotated_90(dmp.goal_)
    k = demo.n_samples // 2
    out = dmp.reproduce(goal_switch=(demo.t[k], new_goal))
    np.testing.assert_allclose(out[: k + 1], dmp.reproduce()[: k + 1], rtol=1e-12)
    assert mf.log_euclidean(out[: k + 1], demo.X[: k + 1]).max() < 1e-3
    demo_step = mf.log_euclidean(demo.X[1:], demo.X[:-1]).max()
    assert mf.log_euclidean(out[1:], out[:-1]).max() < 3 * demo_step
    assert mf.log_euclidean(out[-1], new_goal) < 1e-3
    # the goal filter has visibly reached the new goal well before the end
    assert mf.log_euclidean(out[-1], demo.X[-1]) > 1.0


def test_goal_switch_before_the_start_equals_a_filtered_new_goal(dmp):
    new_goal = _rotated_90(dmp.goal_)
    out = dmp.reproduce(goal_switch=(-1.0, new_goal))
    assert mf.log_euclidean(out[-1], new_goal) < 1e-3
    late = dmp.reproduce(goal_switch=(100.0, new_goal))
    np.testing.assert_array_equal(late, dmp.reproduce())


def test_temporal_scaling_keeps_the_path(demo, dmp):
    # same grid stretched with tau: the identical discrete profile
    slow = dmp.reproduce(tau=2 * dmp.tau_)
    np.testing.assert_allclose(slow, dmp.reproduce(), rtol=1e-12)
    # the demonstration's time step over a twice slower movement: every other
    # sample follows the same path, up to the finer Euler discretization
    t = 0.01 * np.arange(2 * demo.n_samples - 1)
    slow = dmp.reproduce(t, tau=2 * dmp.tau_)
    assert mf.log_euclidean(slow[::2], demo.X).mean() < 2e-3
    fast = dmp.reproduce(0.01 * np.arange(200), tau=dmp.tau_ / 2)
    assert mf.log_euclidean(fast[-1], dmp.goal_) < 0.05
    assert mf.log_euclidean(fast[100], demo.X[200]) < 0.05


def test_batched_goals_equal_the_loop(dmp):
    goals = mf.random_spd(2, (5,), rng=3, cond=4.0, scale=100.0)
    batch = dmp.reproduce(goal=goals)
    assert batch.shape == (5, 400, 2, 2)
    for b, goal in enumerate(goals):
        np.testing.assert_allclose(batch[b], dmp.reproduce(goal=goal), rtol=1e-10)


def test_batched_starts_and_switches_equal_the_loop(demo, dmp):
    starts = mf.random_spd(2, (3,), rng=4, cond=4.0, scale=100.0)
    new = mf.random_spd(2, (3,), rng=5, cond=4.0, scale=100.0)
    t_switch = demo.t[150]
    batch = dmp.reproduce(start=starts, goal_switch=(t_switch, new))
    for b in range(3):
        single = dmp.reproduce(start=starts[b], goal_switch=(t_switch, new[b]))
        np.testing.assert_allclose(batch[b], single, rtol=1e-10)


@pytest.mark.parametrize("m", [2, 3])
def test_batched_starts_with_one_switched_goal_equal_the_loop(m):
    """A batch of starts under one goal switch: the goal filter broadcasts over the batch."""
    demo = _smooth_demo(m, n=60, seed=8)
    dmp = SPDDMP(n_basis=15).fit(demo)
    starts = mf.random_spd(m, (3,), rng=9, cond=4.0)
    switch = (demo.t[30], mf.random_spd(m, rng=10, cond=4.0))
    batch = dmp.reproduce(start=starts, goal_switch=switch)
    assert batch.shape == (3, 60, m, m)
    for b in range(3):
        single = dmp.reproduce(start=starts[b], goal_switch=switch)
        np.testing.assert_allclose(batch[b], single, rtol=1e-10)


def test_batched_3x3_equals_the_loop():
    demo = _smooth_demo(3, n=60, seed=7)
    dmp = SPDDMP(n_basis=20).fit(demo)
    goals = mf.random_spd(3, (3,), rng=6)
    batch = dmp.reproduce(goal=goals)
    for b in range(3):
        np.testing.assert_allclose(batch[b], dmp.reproduce(goal=goals[b]), rtol=1e-10)


def test_converges_to_the_goal_from_any_start(dmp):
    # the forcing term fades with the phase; the attractor remains
    starts = mf.random_spd(2, (6,), rng=8, cond=100.0, scale=1.0)
    out = dmp.reproduce(0.01 * np.arange(2000), start=starts)
    assert np.all(mf.affine_invariant(out[:, -1], dmp.goal_) < 1e-8)


# ------------------------------------------------------------------ several demonstrations


def test_identical_demonstrations_fit_like_one(demo, dmp):
    joint = SPDDMP().fit([demo, demo, demo])
    # the weights are large (paper coordinates scale with the stiffness) and
    # ill-conditioned, so compare what they produce
    assert mf.log_euclidean(joint.reproduce(), dmp.reproduce()).max() < 1e-9
    np.testing.assert_allclose(joint.start_, demo.X[0], rtol=1e-10)
    np.testing.assert_allclose(joint.goal_, demo.X[-1], rtol=1e-10)


def test_several_demonstrations_share_a_frechet_mean_start_and_goal():
    demos = [
        rotating_stiffness(n_samples=200, eigenvalues=(300 + 50 * k, 100), angle=a)
        for k, a in enumerate([1.3, 1.5, 1.7])
    ]
    dmp = SPDDMP().fit(demos)
    np.testing.assert_allclose(
        dmp.start_, mf.frechet_mean(np.stack([d.X[0] for d in demos])), rtol=1e-10
    )
    np.testing.assert_allclose(
        dmp.goal_, mf.frechet_mean(np.stack([d.X[-1] for d in demos])), rtol=1e-10
    )
    mean_path = mf.frechet_mean(np.stack([d.X[100] for d in demos]))
    out = dmp.reproduce()
    assert mf.log_euclidean(out[100], mean_path) < 0.05
    assert mf.log_euclidean(out[-1], dmp.goal_) < 1e-3
    # each demonstration's own start and goal: the profile leaves and ends there
    for d in demos:
        own = dmp.reproduce(start=d.X[0], goal=d.X[-1])
        np.testing.assert_allclose(own[0], d.X[0], rtol=1e-12)
        assert mf.log_euclidean(own[-1], d.X[-1]) < 1e-3


# ------------------------------------------------------------------ online


def test_act_with_set_goal_agrees_with_goal_switch(dmp):
    new_goal = _rotated_90(dmp.goal_)
    start = mf.random_spd(2, rng=9, cond=4.0, scale=100.0)
    dmp.reset(dt=0.01, start=start, tau=3.0)
    online = []
    for k in range(300):
        if k == 120:
            dmp.set_goal(new_goal)
        online.append(dmp.act())
    t = 0.01 * np.arange(300)
    offline = dmp.reproduce(t, start=start, tau=3.0, goal_switch=(t[120], new_goal))
    np.testing.assert_allclose(
        np.array(online), offline, rtol=1e-12, atol=1e-12 * np.abs(offline).max()
    )


def test_act_agrees_with_reproduce_for_3x3():
    demo = _smooth_demo(3, n=40, seed=11)
    dmp = SPDDMP(n_basis=15).fit(demo)
    dmp.reset(dt=0.02)
    online = np.array([dmp.act() for _ in range(40)])
    offline = dmp.reproduce(0.02 * np.arange(40))
    np.testing.assert_allclose(online, offline, rtol=1e-12, atol=1e-12 * np.abs(offline).max())


def test_a_perturbed_state_returns_to_the_learned_behaviour(demo, dmp):
    dmp.reset(dt=0.01)
    online, distance = [], []
    for k in range(demo.n_samples):
        if k == 150:
            dmp.set_state(mf.random_spd(2, rng=12, cond=2.0, scale=150.0))
        online.append(dmp.act())
    distance = mf.log_euclidean(np.array(online), demo.X)
    assert distance[150] > 0.3
    assert distance[250] < distance[150] / 10
    assert distance[-1] < 1e-4
    assert np.all(mf.is_spd(np.array(online)))


def test_supports_goal_switching():
    assert SPDDMP.supports_goal_switching is True


# ------------------------------------------------------------------ persistence


def test_save_load_round_trip_of_whitened_coordinates(tmp_path, demo):
    # the default coordinates go through the round trip of every DMP (test_coordinate_dmps.py)
    dmp = SPDDMP(n_basis=30, alpha_z=50.0, beta_z=12.0, whiten=True).fit(demo)
    path = tmp_path / "dmp.npz"
    dmp.save(path)
    for loaded in (SPDDMP.load(path), methods.load(path)):
        assert isinstance(loaded, SPDDMP)
        assert loaded.get_params() == dmp.get_params()
        np.testing.assert_array_equal(loaded.reproduce(), dmp.reproduce())
        switch = (1.0, _rotated_90(demo.X[-1]))
        np.testing.assert_array_equal(
            loaded.reproduce(goal_switch=switch), dmp.reproduce(goal_switch=switch)
        )


# ------------------------------------------------------------------ fitted attributes


def _saved_and_loaded(dmp: SPDDMP, tmp_path) -> SPDDMP:
    """``dmp`` through a file: a model built afresh from its attributes."""
    dmp.save(tmp_path / "copy.npz")
    return SPDDMP.load(tmp_path / "copy.npz")


def test_assigned_weights_are_what_reproduce_and_act_run(dmp, tmp_path):
    edited = copy.deepcopy(dmp)
    before = edited.reproduce()
    edited.weights_ = np.zeros_like(edited.weights_)
    edited.goal_ = edited.start_.copy()
    after = edited.reproduce()
    # no forcing and the goal at the start: the attractor stays at rest
    np.testing.assert_allclose(after, np.broadcast_to(edited.start_, after.shape), rtol=1e-12)
    assert mf.log_euclidean(after, before).max() > 0.1
    edited.reset(dt=0.01)
    online = np.array([edited.act() for _ in range(50)])
    np.testing.assert_allclose(online, after[:50], rtol=1e-12)


def test_in_place_edits_of_weights_are_honoured(dmp, tmp_path):
    edited = copy.deepcopy(dmp)
    edited.reproduce()
    edited.weights_[:] *= 2.0
    reference = _saved_and_loaded(edited, tmp_path)
    np.testing.assert_array_equal(edited.reproduce(), reference.reproduce())
    assert mf.log_euclidean(edited.reproduce(), dmp.reproduce()).max() > 1e-3


def test_assigned_base_and_gains_are_what_runs(dmp, tmp_path):
    edited = copy.deepcopy(dmp)
    before = edited.reproduce()
    edited.base_ = mf.random_spd(2, rng=3, cond=4.0, scale=100.0)
    edited.alpha_z = 40.0
    fresh = _saved_and_loaded(edited, tmp_path)
    np.testing.assert_array_equal(edited.reproduce(), fresh.reproduce())
    assert mf.log_euclidean(edited.reproduce(), before).max() > 1e-3


@pytest.mark.parametrize(
    "name, value, match",
    [
        ("weights_", np.zeros((3, 3)), r"weights_ must have shape \(n_basis, n\) = \(50, 3\)"),
        ("weights_", np.full((50, 3), np.nan), "weights_ must be finite"),
        ("weights_", np.zeros((50, 3), dtype=complex), "weights_ must be an array of real"),
        ("base_", np.eye(3), r"weights_ must have shape .* 3x3 matrices"),
        ("base_", -np.eye(2), "base_ must be symmetric positive definite"),
        ("goal_", np.eye(3), r"goal_ must have shape \(2, 2\)"),
        ("t_", np.array([0.0, 0.0, 1.0]), "t_"),
        ("tau_", -1.0, "tau_ must be a finite number > 0"),
    ],
)
def test_bad_assigned_attributes_are_refused_on_use(dmp, name, value, match):
    edited = copy.deepcopy(dmp)
    setattr(edited, name, value)
    with pytest.raises(ValueError, match=match):
        edited.reproduce()
    with pytest.raises(ValueError, match=match):
        edited.reset(dt=0.01)


def test_editing_the_model_during_a_rollout_asks_for_reset(dmp):
    edited = copy.deepcopy(dmp)
    edited.reset(dt=0.01)
    edited.act()
    edited.weights_ = edited.weights_ * 0.5
    with pytest.raises(RuntimeError, match="changed since reset"):
        edited.act()
    edited.reset(dt=0.01)
    edited.act()


# ------------------------------------------------------------------ bad input


def test_too_few_samples():
    short = Demonstration(t=[0.0, 0.1], X=np.stack([np.eye(2), 2 * np.eye(2)]))
    with pytest.raises(ValueError, match="at least 3 samples"):
        SPDDMP().fit(short)


def test_mixed_sizes(demo):
    with pytest.raises(ValueError, match="same size"):
        SPDDMP().fit([demo, _smooth_demo(3)])


def test_non_spd_sample_is_reported_with_its_index(demo):
    x = demo.X.copy()
    x[7] = np.diag([1.0, -1.0])
    with pytest.raises(ValueError, match="index 7"):
        SPDDMP().fit(Demonstration(t=demo.t, X=x))


def test_nan_and_non_increasing_times(demo):
    x = demo.X.copy()
    x[3, 0, 0] = np.nan
    with pytest.raises(ValueError, match="finite"):
        SPDDMP().fit(Demonstration(t=demo.t, X=x))
    t = demo.t.copy()
    t[5] = t[4]
    with pytest.raises(ValueError, match="strictly increasing"):
        SPDDMP().fit(Demonstration(t=t, X=demo.X))


def test_failed_fit_leaves_the_previous_fit_intact(demo):
    dmp = SPDDMP().fit(demo)
    before = dmp.reproduce()
    with pytest.raises(ValueError):
        dmp.fit([demo, _smooth_demo(3)])
    np.testing.assert_array_equal(dmp.reproduce(), before)


# the bad gains, rollout and online arguments every DMP shares: test_coordinate_dmps.py


def test_bad_whiten(demo):
    with pytest.raises(ValueError, match="whiten"):
        SPDDMP(whiten="yes").fit(demo)


def test_bad_online_state(dmp):
    dmp.reset(dt=0.01)
    with pytest.raises(ValueError, match="X must be symmetric positive definite"):
        dmp.set_state(-np.eye(2))


def test_single_time_gives_the_start(dmp):
    start = mf.random_spd(2, rng=13, cond=3.0, scale=50.0)
    out = dmp.reproduce([2.5], start=start, goal_switch=(0.0, np.eye(2)))
    assert out.shape == (1, 2, 2)
    np.testing.assert_allclose(out[0], start, rtol=1e-12)


def test_grid_offset_shifts_the_movement(dmp):
    # the movement starts at t[0], whatever its value
    later = dmp.reproduce(dmp.t_ + 10.0)
    np.testing.assert_allclose(later, dmp.reproduce(), rtol=1e-9)


def test_a_step_too_large_for_the_gains_warns():
    """20 samples per tau give dt / tau * alpha_z = 3.4 > 1.657 with the defaults."""
    coarse = rotating_stiffness(n_samples=20, dt=0.2)
    dmp = SPDDMP(n_basis=10).fit(coarse)
    with pytest.warns(StepSizeWarning, match="at least 40 samples per tau"):
        with pytest.raises(ValueError, match="overflowed"):
            dmp.reproduce()
    with pytest.warns(StepSizeWarning):
        dmp.reset(dt=0.2)
    fine = SPDDMP(n_basis=10).fit(rotating_stiffness(n_samples=40, dt=0.1))
    with warnings.catch_warnings():
        warnings.simplefilter("error", StepSizeWarning)
        fine.reproduce()


# ------------------------------------------------------------------ extreme hyper-parameters


def test_an_unstable_step_is_a_clear_error_not_a_zero_division(demo):
    dmp = SPDDMP(beta_z=1e6).fit(demo)
    with pytest.warns(StepSizeWarning, match="beta_z=1e\\+06"):
        with pytest.raises(ValueError, match="overflowed"):
            dmp.reproduce()
    with pytest.warns(StepSizeWarning):
        dmp.reset(dt=0.01)
    with pytest.raises(ValueError, match="overflowed"):
        for _ in range(demo.n_samples):
            dmp.act()


def test_a_huge_basis_is_refused_with_the_memory_it_needs(demo):
    with pytest.raises(ValueError, match=r"n_basis = 100000 would need 149\.3 GiB .*n_basis <= "):
        SPDDMP(n_basis=10**5).fit(demo)


def test_the_memory_bound_is_the_formula(demo, monkeypatch):
    import methods.dmp.spd_dmp as module

    rows = demo.n_samples - 1
    n = 40
    monkeypatch.setattr(module, "FIT_MEMORY_LIMIT", 8 * (2 * n**2 + rows * n))
    SPDDMP(n_basis=n).fit(demo)
    with pytest.raises(ValueError, match=f"use n_basis <= {n}"):
        SPDDMP(n_basis=n + 1).fit(demo)


def test_a_phase_decay_too_fast_for_float64_names_alpha_x(demo):
    with pytest.raises(ValueError, match="alpha_x = 1000 is too large .*smaller alpha_x"):
        SPDDMP(alpha_x=1000).fit(demo)


@pytest.mark.parametrize("demos", [None, 3, "demo.npz", np.eye(2)])
def test_fit_of_something_else_than_demonstrations(demos):
    with pytest.raises(ValueError, match="demos must be a spd_envs.Demonstration or a sequence"):
        SPDDMP().fit(demos)


def test_an_edited_model_is_validated_before_it_is_saved(dmp, tmp_path):
    edited = copy.deepcopy(dmp)
    edited.weights_ = edited.weights_[:, :2]
    with pytest.raises(ValueError, match="weights_ must have shape"):
        edited.save(tmp_path / "bad.npz")
    assert not (tmp_path / "bad.npz").exists()
