"""Tests of the start-conditioned mean skill: the regression, generalization, the contract."""

import numpy as np
import pytest

import methods
from methods.blends.start_conditioned import StartConditionedMean
from spd_envs import Demonstration
from spd_envs.demos import rotating_stiffness
from spd_envs.manifold import exp_map, is_spd, log_euclidean, mat, random_spd, sqrtm

GOAL = random_spd(2, rng=11, cond=3.0, scale=5.0)
U = np.linspace(0.0, 1.0, 120)
SHAPE = np.stack([np.sin(np.pi * U), U * (1 - U), np.cos(np.pi * U / 2)], 1)


def _skill(start):
    """A skill in which the start's offset acts linearly at every phase (known B(u))."""
    base = (1 - U)[:, None] * np.array([0.6, -0.4, 0.3]) + 0.3 * SHAPE * (1 - U)[:, None]
    gain = (1 - U) ** 2
    y = base + gain[:, None] * (start - np.array([0.6, -0.4, 0.3]))
    root = sqrtm(GOAL)
    return Demonstration(t=0.02 * np.arange(U.size), X=exp_map(GOAL, root @ mat(y) @ root))


def _starts(count, seed):
    rng = np.random.default_rng(seed)
    return np.array([0.6, -0.4, 0.3]) + 0.2 * rng.standard_normal((count, 3))


def test_registered():
    assert "start-conditioned" in methods.available()
    assert isinstance(methods.make("start-conditioned"), StartConditionedMean)
    assert methods.label("start-conditioned") == "Start-conditioned mean"


def test_generalizes_to_an_unseen_start():
    demos = [_skill(s) for s in _starts(5, 0)]
    model = StartConditionedMean(shrinkage=1e-8).fit(demos)
    test = _skill(_starts(1, 1)[0])
    X = model.reproduce(test.t, start=test.X[0])
    # the offset of this skill is exactly linear in the start: recovered to round-off
    # up to the end correction, which is zero here (every demonstration ends at the goal)
    assert np.max(log_euclidean(X, test.X)) < 1e-6
    mean_only = StartConditionedMean(shrinkage=1e6).fit(demos).reproduce(test.t, start=test.X[0])
    assert np.mean(log_euclidean(mean_only, test.X)) > 100 * np.mean(log_euclidean(X, test.X))


def test_regression_matches_an_independent_least_squares():
    demos = [_skill(s) for s in _starts(6, 2)]
    lam = 0.5
    model = StartConditionedMean(shrinkage=lam).fit(demos)
    inv = np.linalg.inv(sqrtm(model.goal_))

    def whiten(x):
        w, v = np.linalg.eigh(inv @ x @ inv)
        s = (v * np.log(w)) @ v.T
        return np.array([s[0, 0], s[1, 1], np.sqrt(2) * s[0, 1]])

    Y = np.array([[whiten(x) for x in d.X] for d in demos])
    dev = Y - Y.mean(0)
    D = dev[:, 0]
    S = D.T @ D / len(demos)
    k = 40
    # ridge: minimize sum_d |dev_d(k) - B D_d|^2 / D + lam tr(S)/3 |B|^2
    B = np.linalg.solve(S + lam * np.trace(S) / 3 * np.eye(3), (dev[:, k].T @ D / len(demos)).T).T
    np.testing.assert_allclose(model.regression_[k], B, atol=1e-10)


def test_starts_at_the_start_ends_at_the_goal_and_is_spd():
    demos = [_skill(s) for s in _starts(3, 3)]
    model = methods.make("start-conditioned").fit(demos)
    for x0 in random_spd(2, 20, rng=4, cond=10.0, scale=5.0):
        X = model.reproduce(np.linspace(0, 3.0, 200), start=x0)
        assert np.all(is_spd(X))
        np.testing.assert_allclose(X[0], x0, rtol=1e-10)
        assert log_euclidean(X[-1], model.goal_) < 1e-10


def test_new_goal_online_and_save_load(tmp_path):
    demos = [_skill(s) for s in _starts(3, 5)]
    model = StartConditionedMean().fit(demos)
    new = random_spd(2, rng=6, cond=2.0, scale=3.0)
    X = model.reproduce(demos[0].t, start=demos[1].X[0], goal=new)
    assert log_euclidean(X[-1], new) < 1e-10
    model.reset(dt=0.02, start=demos[1].X[0], goal=new)
    online = np.array([model.act() for _ in range(demos[0].n_samples)])
    np.testing.assert_allclose(online, X, atol=1e-12)
    path = tmp_path / "m.npz"
    model.save(path)
    back = methods.load(path)
    np.testing.assert_allclose(back.reproduce(start=demos[2].X[0]),
                               model.reproduce(start=demos[2].X[0]), atol=0)


def test_one_demonstration_is_replayed():
    demo = _skill(_starts(1, 7)[0])
    X = StartConditionedMean().fit(demo).reproduce(demo.t, start=demo.X[0])
    assert np.max(log_euclidean(X, demo.X)) < 1e-10


@pytest.mark.parametrize("params, match", [({"shrinkage": 0.0}, "shrinkage"),
                                           ({"n_phase": 1}, "n_phase")])
def test_bad_input(params, match):
    demos = [_skill(s) for s in _starts(3, 8)]
    with pytest.raises(ValueError, match=match):
        StartConditionedMean(**params).fit(demos)
    model = StartConditionedMean().fit(demos)
    with pytest.raises(methods.GoalSwitchingNotSupported, match="goal_switch"):
        model.reproduce(goal_switch=(0.5, GOAL))
    with pytest.raises(ValueError, match="start"):
        model.reproduce(start=np.eye(3))


def test_copies_of_one_demonstration_learn_no_start_regression():
    # before: |B| = 0.75 from round-off, 1.58 (Log-Euclidean) from the one-copy model
    demo = rotating_stiffness()
    one = StartConditionedMean().fit(demo)
    three = StartConditionedMean().fit([demo, demo, demo])
    assert np.all(three.regression_ == 0)
    start = np.diag([150.0, 300.0])
    np.testing.assert_allclose(three.reproduce(start=start), one.reproduce(start=start),
                               rtol=1e-10, atol=1e-10 * 400)


def test_different_demonstrations_that_share_a_start_learn_no_start_regression():
    # before: |B| = 1.4e16 and NaN or inf from any other start, with no warning
    demos = [rotating_stiffness(angle=a) for a in (np.pi / 2, np.pi / 3, 2 * np.pi / 3)]
    model = StartConditionedMean().fit(demos)
    assert np.all(model.regression_ == 0)
    assert np.all(is_spd(model.reproduce(start=np.diag([150.0, 300.0]))))


def test_a_start_the_model_cannot_extrapolate_to_is_an_error_not_nan():
    # a regression that extrapolates a start's offset a thousandfold overflows expm
    model = StartConditionedMean().fit([_skill(s) for s in _starts(3, 8)])
    model.regression_ = 1e3 * model.regression_
    start = model.reproduce()[0] * 3.0
    with pytest.raises(ValueError, match="not a finite SPD matrix"):
        model.reproduce(start=start)
    model.reset(dt=0.02, start=start)
    model.act()
    with pytest.raises(ValueError, match="not a finite SPD matrix"):
        for _ in range(U.size):
            model.act()


def test_an_n_phase_that_would_not_fit_in_memory_is_refused_up_front():
    with pytest.raises(ValueError, match=r"n_phase = 1000000000 would need .* GiB"):
        StartConditionedMean(n_phase=10**9).fit([_skill(s) for s in _starts(3, 8)])
