"""Tests of methods.RiemannianGMR (the Policy on top of the GMM/GMR numerics)."""

from __future__ import annotations

import copy
import json
import warnings

import numpy as np
import pytest
from helpers import corrupted_save

import methods
from evaluation.bench.methods import REFERENCE_ERRORS
from methods import GoalSwitchingNotSupported, NotFittedError, RiemannianGMR
from methods.base import METADATA_KEY
from methods.gmr import GMRRegularizationWarning
from spd_envs import Demonstration
from spd_envs.manifold import ConvergenceError, affine_invariant, is_spd, log_euclidean, random_spd
from spd_envs.mass_spring_damper.demos import rotating_stiffness, rotating_stiffness_profile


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


def test_default_mean_iterations_fit_spread_ill_conditioned_samples():
    """Two 3x3 samples of condition 1e6, 18.7 apart: their Fréchet mean needs about 50
    line-searched iterations, more than the 20 the M-step once allowed."""
    a, b = random_spd(3, 2, rng=np.random.default_rng(4), cond=1e6)
    demo = Demonstration(t=np.linspace(0.0, 1.0, 6), X=np.stack([a, b] * 3))
    with pytest.raises(ConvergenceError, match="mean_max_iter=20"):
        RiemannianGMR(n_states=1, mean_max_iter=20).fit(demo)
    (mean,) = RiemannianGMR(n_states=1).fit(demo).means_X_
    # the mean of two equally weighted points is their geodesic midpoint: equidistant,
    # at half their distance (which round-off knows to ~1e-7 relative at this conditioning)
    to_a, to_b = float(affine_invariant(mean, a)), float(affine_invariant(mean, b))
    assert to_a == pytest.approx(to_b, abs=1e-8)
    assert to_a + to_b == pytest.approx(float(affine_invariant(a, b)), rel=1e-6)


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
        (dict(random_state=1.5), r"random_state must be an integer >= 0; found 1\.5 .*or None"),
        (dict(random_state=-1), "random_state must be an integer >= 0"),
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
    with pytest.raises(ValueError, match="spd_envs.Demonstration"):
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
    # (reproduce, reset and act before fit, act before reset: the contract's checks)
    model = RiemannianGMR(2)
    with pytest.raises(NotFittedError):
        model.act()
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


# ------------------------------------------------------------------ fitted attributes and files


def test_assigned_attributes_are_what_predict_runs(fitted):
    edited = copy.deepcopy(fitted)
    before = edited.reproduce()
    # one component: the profile follows its regression line exactly
    edited.priors_ = np.ones(1)
    edited.means_t_ = edited.means_t_[:1].copy()
    edited.means_X_ = edited.means_X_[:1].copy()
    edited.covariances_ = edited.covariances_[:1].copy()
    alone = edited.reproduce()
    assert log_euclidean(alone, before).max() > 1e-2
    edited.covariances_[0, 0, 1:] = edited.covariances_[0, 1:, 0] = 0.0  # in place
    flat = edited.reproduce()
    np.testing.assert_allclose(flat, np.broadcast_to(edited.means_X_[0], flat.shape), rtol=1e-9)


def _corrupted(fitted, tmp_path, **arrays):
    return corrupted_save(fitted, tmp_path / "gmr.npz", **arrays)


def _cov_with(fitted, index, value):
    cov = fitted.covariances_.copy()
    cov[index] = value
    return cov


@pytest.mark.parametrize(
    "change, match",
    [
        (lambda f: {"priors_": np.r_[np.nan, f.priors_[1:]]}, "priors_ must be finite"),
        (lambda f: {"priors_": -f.priors_}, "priors_ must be positive and sum to 1"),
        (lambda f: {"priors_": 2 * f.priors_}, "priors_ must be positive and sum to 1"),
        (lambda f: {"means_t_": f.means_t_[:-1]}, r"means_t_ must have shape \(K,\) = \(6,\)"),
        (lambda f: {"means_X_": -f.means_X_}, "means_X_ must be symmetric positive definite"),
        (lambda f: {"covariances_": _cov_with(f, (0, 0, 0), np.nan)}, "covariances_ must be fin"),
        (lambda f: {"covariances_": -f.covariances_}, "covariances_ must be symmetric positive"),
        (lambda f: {"covariances_": f.covariances_[:, :3, :3]}, r"covariances_ must have shape"),
        (lambda f: {"n_iter_": np.array("7")}, "n_iter_ must be"),
        (lambda f: {"loglik_": f.loglik_[:-1]}, r"loglik_ must have shape \(n_iter_ \+ 1,\)"),
        (lambda f: {"converged_": np.array(3.0)}, "converged_ must be True or False"),
        (lambda f: {"t_": f.t_[::-1]}, "t_"),
    ],
)
def test_bad_files_are_refused_at_load(fitted, tmp_path, change, match):
    path = _corrupted(fitted, tmp_path, **change(fitted))
    with pytest.raises(ValueError, match=match):
        methods.load(path)
    edited = copy.deepcopy(fitted)
    for name, value in change(fitted).items():
        setattr(edited, name, value.item() if value.ndim == 0 else value)
    with pytest.raises(ValueError, match=match):
        edited.reproduce()


def test_bad_saved_hyper_parameters_are_refused_at_load(fitted, tmp_path):
    path = _corrupted(fitted, tmp_path)
    with np.load(path) as data:
        content = dict(data)
    meta = json.loads(str(content[METADATA_KEY][()]))
    meta["params"]["gmr_tol"] = -1.0
    content[METADATA_KEY] = np.array(json.dumps(meta))
    np.savez(path, **content)
    with pytest.raises(ValueError, match="gmr_tol must be a finite number > 0"):
        methods.load(path)
    bad = copy.deepcopy(fitted)
    bad.gmr_tol = -1.0
    with pytest.raises(ValueError, match="gmr_tol"):
        bad.save(tmp_path / "other.npz")


@pytest.mark.parametrize("t", [[1e300], [-1e300], [0.0, 1e8]])
def test_query_times_beyond_float64_are_a_clear_error(fitted, t):
    with pytest.raises(ValueError, match=r"t: the GMR prediction breaks down .*\[0, 3\.99\] s"):
        fitted.reproduce(t=t)
    with pytest.raises(ValueError, match="breaks down"):
        fitted.predict(t, return_cov=True)


def test_an_edited_model_is_validated_before_it_is_saved(fitted, tmp_path):
    edited = copy.deepcopy(fitted)
    edited.priors_ = edited.priors_ * 3
    with pytest.raises(ValueError, match="priors_ must be positive and sum to 1"):
        edited.save(tmp_path / "bad.npz")
    assert not (tmp_path / "bad.npz").exists()


def test_a_reg_not_negligible_against_the_time_span_of_a_state_warns():
    # the fit depends on the time unit there: mean LE 0.41 at 0.04 s against 0.04 at 4 s
    demo = rotating_stiffness(n_samples=50)
    fast = Demonstration(t=demo.t / 100, X=demo.X)
    with pytest.warns(GMRRegularizationWarning, match="time unit"):
        RiemannianGMR(n_states=4).fit(fast)
    with warnings.catch_warnings():
        warnings.simplefilter("error", GMRRegularizationWarning)
        RiemannianGMR(n_states=4).fit(demo)
        RiemannianGMR(n_states=4, reg=1e-8).fit(fast)
