"""Tests of methods.RiemannianGMR (the Policy on top of the GMM/GMR numerics)."""

from __future__ import annotations

import numpy as np
import pytest

import methods
from evaluation.bench.methods import REFERENCE_ERRORS
from methods import GoalSwitchingNotSupported, NotFittedError, RiemannianGMR
from spd_envs import Demonstration
from spd_envs.demos import rotating_stiffness, rotating_stiffness_profile
from spd_envs.manifold import is_spd, log_euclidean


@pytest.fixture(scope="module")
def demo() -> Demonstration:
    return rotating_stiffness()


@pytest.fixture(scope="module")
def fitted(demo) -> RiemannianGMR:
    return RiemannianGMR(n_states=6).fit(demo)


def test_errors_decrease_with_states_and_beat_the_matlab_code(demo):
    """The paper's Section IV-C: 1, 4, 7, 10 states on the rotating stiffness."""
    errors = []
    for k in (1, 4, 7, 10):
        model = RiemannianGMR(n_states=k).fit(demo)
        out = model.reproduce()
        assert out.shape == demo.X.shape and np.all(is_spd(out))
        errors.append(float(np.mean(log_euclidean(out, demo.X))))
        assert errors[-1] <= REFERENCE_ERRORS[k], (k, errors[-1])
    assert np.all(np.diff(errors) < 0), errors
    assert errors[-1] < 2e-2


def test_fitted_attributes(fitted, demo):
    k = fitted.priors_.size
    assert k == 6
    assert fitted.means_X_.shape == (k, 2, 2) and fitted.covariances_.shape == (k, 4, 4)
    assert fitted.priors_.sum() == pytest.approx(1.0)
    assert fitted.loglik_.shape == (fitted.n_iter_ + 1,)
    assert np.all(np.diff(fitted.loglik_) >= -1e-10 * np.abs(fitted.loglik_[1:]))
    assert isinstance(fitted.converged_, bool) and fitted.converged_
    np.testing.assert_array_equal(fitted.t_, demo.t)
    assert fitted.get_params()["n_states"] == 6


def test_reproduce_default_grid_and_other_grid(fitted, demo):
    np.testing.assert_array_equal(fitted.reproduce(), fitted.reproduce(demo.t))
    coarse = demo.t[::10]
    np.testing.assert_allclose(fitted.reproduce(coarse), fitted.reproduce()[::10], rtol=1e-12)
    assert fitted.reproduce(1.0).shape == (1, 2, 2)


def test_predict_with_covariance(fitted, demo):
    mean, cov = fitted.predict(demo.t[::40], return_cov=True)
    np.testing.assert_array_equal(mean, fitted.reproduce(demo.t[::40]))
    assert cov.shape == (10, 3, 3)
    np.testing.assert_allclose(cov, np.swapaxes(cov, -1, -2), atol=0)
    assert np.linalg.eigvalsh(cov).min() > 0


def test_act_steps_through_time_like_reproduce(fitted, demo):
    dt = 0.03
    fitted.reset(dt=dt)
    online = np.stack([fitted.act() for _ in range(120)])
    grid = demo.t[0] + dt * np.arange(120)  # runs past the demo's end (3.99 s)
    np.testing.assert_allclose(online, fitted.reproduce(grid), rtol=1e-12)
    fitted.reset(dt=dt)
    np.testing.assert_allclose(fitted.act(observation=np.zeros(4)), online[0], rtol=1e-12)


def test_no_goal_switching(fitted, demo):
    assert RiemannianGMR.supports_goal_switching is False
    goal = demo.X[0]
    with pytest.raises(GoalSwitchingNotSupported, match="no goal to switch"):
        fitted.set_goal(goal)
    with pytest.raises(GoalSwitchingNotSupported, match="no goal"):
        fitted.reproduce(goal=goal)
    with pytest.raises(GoalSwitchingNotSupported, match="no goal"):
        fitted.reproduce(goal_switch=(2.0, goal))
    with pytest.raises(GoalSwitchingNotSupported, match="no goal"):
        fitted.reset(dt=0.01, goal=goal)


def test_save_load_round_trip(fitted, demo, tmp_path):
    path = tmp_path / "gmr.npz"
    fitted.save(path)
    for loaded in (methods.load(path), RiemannianGMR.load(path)):
        assert isinstance(loaded, RiemannianGMR)
        assert loaded.get_params() == fitted.get_params()
        np.testing.assert_array_equal(loaded.reproduce(), fitted.reproduce())
        assert loaded.n_iter_ == fitted.n_iter_ and loaded.converged_ is fitted.converged_
        np.testing.assert_array_equal(loaded.loglik_, fitted.loglik_)


def test_several_demonstrations():
    t = 0.02 * np.arange(100)
    demos = [
        Demonstration(t=t, X=rotating_stiffness_profile(t, eigenvalues=lam, angle=angle))
        for lam, angle in [((400, 100), 1.5), ((380, 110), 1.6), ((420, 90), 1.45)]
    ]
    model = RiemannianGMR(n_states=5).fit(demos)
    out = model.reproduce()
    mean_demo = rotating_stiffness_profile(t, eigenvalues=(400, 100), angle=1.5)
    assert np.mean(log_euclidean(out, mean_demo)) < 0.1
    # the mixture saw all 300 samples: the responsibilities cover every demo
    assert model.priors_.size == 5


def test_kmeans_init_reproducible(demo):
    a = RiemannianGMR(n_states=4, init="kmeans", random_state=0).fit(demo)
    b = RiemannianGMR(n_states=4, init="kmeans", random_state=0).fit(demo)
    np.testing.assert_array_equal(a.means_X_, b.means_X_)
    assert np.mean(log_euclidean(a.reproduce(), demo.X)) < 0.1


def test_query_outside_training_range(fitted, demo):
    out = fitted.reproduce(np.array([-1.0, demo.t[-1] + 1.0]))
    assert np.all(np.isfinite(out)) and np.all(is_spd(out))


# --------------------------------------------------------------------- bad input


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(n_states=0), "n_states must be an integer >= 1"),
        (dict(n_states="3"), "n_states must be an integer"),
        (dict(max_iter=-1), "max_iter must be an integer >= 1"),
        (dict(tol=0.0), "tol must be a finite number > 0"),
        (dict(reg=-1e-3), "reg must be a finite number >= 0"),
        (dict(init="grid"), "init must be one of"),
        (dict(random_state=1.5), "random_state must be None or an int"),
        (dict(gmr_tol=float("inf")), "gmr_tol"),
        (dict(gmr_max_iter=0), "gmr_max_iter"),
        (dict(mean_max_iter=0), "mean_max_iter"),
    ],
)
def test_bad_hyper_parameters(kwargs, match):
    with pytest.raises(ValueError, match=match):
        RiemannianGMR(**kwargs).fit(rotating_stiffness(n_samples=20))


def test_more_states_than_samples():
    with pytest.raises(ValueError, match="n_states must be <= the number of samples"):
        RiemannianGMR(n_states=11).fit(rotating_stiffness(n_samples=10))


def test_bad_demonstrations():
    x = rotating_stiffness(n_samples=10).X.copy()
    x[2, 0, 1] = np.nan
    with pytest.raises(ValueError, match="finite"):
        Demonstration(t=np.arange(10.0), X=x)
    x = rotating_stiffness(n_samples=10).X.copy()
    x[5] = np.diag([1.0, -1.0])
    with pytest.raises(ValueError, match="positive definite"):
        Demonstration(t=np.arange(10.0), X=x)
    with pytest.raises(TypeError, match="spd_envs.Demonstration"):
        RiemannianGMR(2).fit([np.eye(2)])
    with pytest.raises(ValueError, match="at least one"):
        RiemannianGMR(2).fit([])
    mixed = [
        rotating_stiffness(n_samples=10),
        Demonstration(t=np.arange(10.0), X=np.tile(np.eye(3), (10, 1, 1))),
    ]
    with pytest.raises(ValueError, match="same size"):
        RiemannianGMR(2).fit(mixed)


def test_not_fitted_and_not_reset():
    model = RiemannianGMR(2)
    with pytest.raises(NotFittedError):
        model.reproduce()
    with pytest.raises(NotFittedError):
        model.reset(dt=0.01)
    model.fit(rotating_stiffness(n_samples=20))
    with pytest.raises(RuntimeError, match=r"reset\(dt=...\)"):
        model.act()
    with pytest.raises(ValueError, match="dt must be a finite number > 0"):
        model.reset(dt=0.0)


def test_bad_query_times(fitted):
    with pytest.raises(ValueError, match="t must be finite"):
        fitted.reproduce(np.array([0.0, np.nan]))
    with pytest.raises(ValueError, match=r"t must have shape \(T,\)"):
        fitted.reproduce(np.zeros((2, 2)))
    with pytest.raises(ValueError, match=r"t must have shape \(T,\)"):
        fitted.reproduce(np.array([]))
    with pytest.raises(ValueError, match="t must be a real array"):
        fitted.reproduce(["a"])
