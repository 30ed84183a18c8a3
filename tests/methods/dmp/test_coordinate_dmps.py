"""The Policy contract shared by the four DMPs, and what sets the three baselines apart.

Every check of the first part runs on SPD-DMP and on the Euclidean, Cholesky
and Log-Euclidean DMPs alike: the comparison of the experiments isolates the
representation only if the four share their behaviour.
"""

from __future__ import annotations

import inspect

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

import methods
from methods import SPDDMP, CholeskyDMP, EuclideanDMP, LogEuclideanDMP, registry
from methods.dmp.coordinate import CoordinateDMP, linear_rollout
from methods.testing import policy_checks
from spd_envs import Demonstration
from spd_envs import manifold as mf
from spd_envs.mass_spring_damper.demos import rotating_stiffness
from spd_envs.spaces import SPDSpace

CLASSES = {
    "spd-dmp": SPDDMP,
    "euclidean-dmp": EuclideanDMP,
    "cholesky-dmp": CholeskyDMP,
    "log-euclidean-dmp": LogEuclideanDMP,
}
BASELINES = ["euclidean-dmp", "cholesky-dmp", "log-euclidean-dmp"]
#: Every registered DMP: the contract below runs on each.
DMP_NAMES = [
    name for name in methods.available()
    if issubclass(registry.entry(name).policy_class or object, (SPDDMP, CoordinateDMP))
]
#: The soft isotropic goal of the paper's argument against the entry-wise DMP.
SOFT_GOAL = 20.0 * np.eye(2)


def _make(name: str, **params):
    return methods.make(name, **params)


@pytest.fixture(scope="module", params=DMP_NAMES)
def name(request) -> str:
    return request.param


@pytest.fixture(scope="module")
def fitted(name, demo):
    return _make(name).fit(demo)


_FITTED = {name: CLASSES[name]().fit(rotating_stiffness()) for name in BASELINES}


def _rotated_90(x: np.ndarray) -> np.ndarray:
    r = np.array([[0.0, -1.0], [1.0, 0.0]])
    return r.T @ x @ r


def _smooth_demo(m: int, n: int = 120, seed: int = 0) -> Demonstration:
    rng = np.random.default_rng(seed)
    a = mf.random_spd(m, rng=rng, cond=5.0, scale=2.0)
    b = mf.random_spd(m, rng=rng, cond=5.0, scale=2.0)
    t = 0.02 * np.arange(n)
    u = t / t[-1]
    return Demonstration(t=t, X=mf.geodesic(a, b, u**3 * (10 - 15 * u + 6 * u**2)))


# ------------------------------------------------------------------ the shared contract


def test_same_hyper_parameters_and_defaults_as_spd_dmp(name):
    shared = {k: v for k, v in SPDDMP().get_params().items() if k != "whiten"}
    params = _make(name).get_params()
    assert {k: params[k] for k in shared} == shared


def test_reproduces_the_paper_demonstration(fitted, demo):
    out = fitted.reproduce()
    assert out.shape == demo.X.shape
    np.testing.assert_allclose(out[0], demo.X[0], rtol=1e-12)
    error = mf.log_euclidean(out, demo.X)
    assert error.mean() <= 1e-4
    assert error.max() <= 1e-3


def test_new_goals_in_a_batch_are_reached_and_equal_the_loop(fitted):
    goals = mf.random_spd(2, (3,), rng=1, cond=3.0, scale=200.0)
    t = 0.01 * np.arange(600)
    batch = fitted.reproduce(t, goal=goals)
    assert batch.shape == (3, 600, 2, 2)
    assert np.all(mf.log_euclidean(batch[:, -1], goals) < 1e-4)
    for b, goal in enumerate(goals):
        np.testing.assert_allclose(batch[b], fitted.reproduce(t, goal=goal), rtol=1e-10)


def test_new_start_is_left_at_rest_and_the_goal_reached(fitted, demo):
    start = mf.random_spd(2, rng=2, cond=2.0, scale=250.0)
    out = fitted.reproduce(start=start)
    np.testing.assert_allclose(out[0], start, rtol=1e-12)
    demo_step = mf.log_euclidean(demo.X[1:], demo.X[:-1]).max()
    assert mf.log_euclidean(out[1], out[0]) < demo_step
    assert mf.log_euclidean(out[-1], fitted.goal_) < 1e-3


def test_goal_switch_at_mid_movement(fitted, demo):
    new_goal = _rotated_90(fitted.goal_)
    k = demo.n_samples // 2
    out = fitted.reproduce(goal_switch=(demo.t[k], new_goal))
    np.testing.assert_allclose(out[: k + 1], fitted.reproduce()[: k + 1], rtol=1e-12)
    assert mf.log_euclidean(out[-1], new_goal) < 1e-3
    assert mf.log_euclidean(out[-1], demo.X[-1]) > 1.0
    late = fitted.reproduce(goal_switch=(100.0, new_goal))
    np.testing.assert_array_equal(late, fitted.reproduce())


def test_batched_starts_and_switches_equal_the_loop(fitted, demo):
    starts = mf.random_spd(2, (2,), rng=4, cond=2.0, scale=200.0)
    new = mf.random_spd(2, (2,), rng=5, cond=2.0, scale=200.0)
    batch = fitted.reproduce(start=starts, goal_switch=(demo.t[150], new))
    for b in range(2):
        single = fitted.reproduce(start=starts[b], goal_switch=(demo.t[150], new[b]))
        np.testing.assert_allclose(batch[b], single, rtol=1e-10)


def test_temporal_scaling_keeps_the_path(fitted, demo):
    np.testing.assert_allclose(fitted.reproduce(tau=2 * fitted.tau_), fitted.reproduce(),
                               rtol=1e-12)
    slow = fitted.reproduce(0.01 * np.arange(2 * demo.n_samples - 1), tau=2 * fitted.tau_)
    assert mf.log_euclidean(slow[::2], demo.X).mean() < 2e-3


def test_act_with_set_goal_agrees_with_goal_switch(fitted):
    # (a rotated goal from a new start takes the entry-wise DMP out of the cone,
    # where act refuses: see the tests of the baselines below)
    new_goal = 1.5 * fitted.goal_
    start = 1.3 * fitted.start_
    fitted.reset(dt=0.01, start=start, tau=3.0)
    online = []
    for k in range(300):
        if k == 120:
            fitted.set_goal(new_goal)
        online.append(fitted.act())
    t = 0.01 * np.arange(300)
    offline = fitted.reproduce(t, start=start, tau=3.0, goal_switch=(t[120], new_goal))
    np.testing.assert_allclose(
        np.array(online), offline, rtol=1e-12, atol=1e-12 * np.abs(offline).max()
    )


@pytest.mark.parametrize("m", [3])
def test_larger_matrices(name, m):
    demo = _smooth_demo(m, seed=m)
    dmp = _make(name, n_basis=30).fit(demo)
    out = dmp.reproduce()
    assert out.shape == demo.X.shape
    assert mf.log_euclidean(out, demo.X).mean() <= 1e-4
    dmp.reset(dt=0.02)
    online = np.array([dmp.act() for _ in range(demo.n_samples)])
    np.testing.assert_allclose(online, out, rtol=1e-10, atol=1e-12 * np.abs(out).max())


def test_save_load_round_trip_with_other_gains(name):
    # the contract's save/load check (class, parameters, profile, goal switch) on
    # non-default hyper-parameters; act, not-fitted and online-before-reset checks
    # of the shared contract run on every method in tests/methods/test_testing.py
    checks = dict(policy_checks(_make(name, n_basis=30, alpha_z=50.0, beta_z=12.0)))
    checks["save_load"]()
    checks["act_equals_reproduce"]()


def test_load_rejects_inconsistent_arrays(tmp_path, name, demo):
    path = tmp_path / "dmp.npz"
    _make(name, n_basis=10).fit(demo).save(path)
    with np.load(path) as data:
        arrays = dict(data)
    arrays["weights_"] = arrays["weights_"][:5]
    bad = tmp_path / "bad.npz"
    np.savez(bad, **arrays)
    with pytest.raises(ValueError, match="weights_"):
        methods.load(bad)


@pytest.mark.parametrize(
    "params, match",
    [
        ({"n_basis": 1}, "n_basis"),
        ({"n_basis": 2.5}, "n_basis"),
        ({"alpha_z": -1.0}, "alpha_z"),
        ({"beta_z": 0.0}, "beta_z"),
        ({"alpha_x": np.nan}, "alpha_x"),
        ({"alpha_g": "fast"}, "alpha_g"),
        ({"regularization": -1e-3}, "regularization"),
    ],
)
def test_bad_hyper_parameters(name, demo, params, match):
    with pytest.raises(ValueError, match=match):
        _make(name, **params).fit(demo)


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"goal": np.eye(3)}, "goal must have shape"),
        ({"goal": np.full((2, 2), np.nan)}, "goal must contain only finite"),
        ({"goal": np.diag([1.0, -2.0])}, "goal must be symmetric positive definite"),
        ({"start": np.ones((2, 2, 2, 2))}, "start must have shape"),
        ({"t": [0.0, 0.2, 0.1]}, "t must be strictly increasing"),
        ({"t": [[0.0, 1.0]]}, "t must have shape"),
        ({"tau": 0.0}, "tau must be"),
        ({"goal_switch": (1.0,)}, "goal_switch must be a pair"),
        ({"goal_switch": (np.nan, np.eye(2))}, "t_switch"),
        ({"goal_switch": (1.0, np.eye(3))}, "new_goal"),
        (
            {"goal": np.stack([np.eye(2)] * 2), "start": np.stack([np.eye(2)] * 3)},
            "same batch size",
        ),
    ],
)
def test_bad_reproduction_arguments(fitted, kwargs, match):
    with pytest.raises(ValueError, match=match):
        fitted.reproduce(**kwargs)


def test_bad_online_arguments(fitted):
    with pytest.raises(ValueError, match="dt"):
        fitted.reset(dt=-0.01)
    with pytest.raises(ValueError, match="goal must have shape"):
        fitted.reset(dt=0.01, goal=np.stack([np.eye(2)] * 2))
    fitted.reset(dt=0.01)
    with pytest.raises(ValueError, match="goal must have shape"):
        fitted.set_goal(np.eye(3))
    with pytest.raises(ValueError, match="goal must be symmetric positive definite"):
        fitted.set_goal(-np.eye(2))


def test_a_step_too_large_for_the_gains_warns(name):
    coarse = rotating_stiffness(n_samples=20, dt=0.2)
    dmp = _make(name, n_basis=10).fit(coarse)
    with pytest.warns(methods.StepSizeWarning, match="at least 40 samples per tau"):
        dmp.reset(dt=0.2)


# ------------------------------------------------------------------ the representations


def test_the_linear_step_against_a_scalar_euler_loop():
    rng = np.random.default_rng(0)
    k, n, az, bz = 50, 3, 20.0, 5.0
    s = rng.uniform(0.005, 0.02, k)
    y0, forcing, goals = rng.normal(size=n), rng.normal(size=(k, n)), rng.normal(size=(k, n))
    out = linear_rollout(y0, goals, forcing, s, az, bz)
    expected = np.empty((k + 1, n))
    for i in range(n):
        y, z = y0[i], 0.0
        expected[0, i] = y
        for j in range(k):
            z = z + s[j] * (az * (bz * (goals[j, i] - y) - z) + forcing[j, i])
            y = y + s[j] * z
            expected[j + 1, i] = y
    np.testing.assert_allclose(out, expected, rtol=1e-12, atol=1e-12)


def test_euclidean_dmp_coordinates_are_the_upper_triangle(demo):
    dmp = EuclideanDMP().fit(demo)
    assert dmp.weights_.shape == (50, 3)
    x = np.array([[3.0, 1.0], [1.0, 2.0]])
    np.testing.assert_array_equal(EuclideanDMP._encode(x), [3.0, 1.0, 2.0])
    np.testing.assert_array_equal(EuclideanDMP._decode(EuclideanDMP._encode(x), 2), x)


def test_cholesky_coordinates_against_numpy():
    x = mf.random_spd(3, (4,), rng=3, cond=20.0)
    y = CholeskyDMP._encode(x)
    factor = np.linalg.cholesky(x)
    np.testing.assert_allclose(y, factor[:, [0, 1, 1, 2, 2, 2], [0, 0, 1, 0, 1, 2]])
    np.testing.assert_allclose(CholeskyDMP._decode(y, 3), x, rtol=1e-12)


def test_log_euclidean_dmp_is_the_entry_wise_dmp_of_the_logarithm(demo):
    """With eigenvalues > 1, logm X is SPD: the Log-Euclidean DMP must equal
    expm of the entry-wise DMP fitted on logm X (Mandel's sqrt 2 scales one
    coordinate, and a linear DMP is equivariant under that)."""
    def spectral(x, fn):  # numpy's eigh, independent of spd_envs.manifold's closed forms
        w, v = np.linalg.eigh(x)
        return (v * fn(w)[..., None, :]) @ np.swapaxes(v, -1, -2)

    log_demo = Demonstration(t=demo.t, X=spectral(demo.X, np.log))
    goal = mf.random_spd(2, rng=7, cond=3.0, scale=50.0)
    le = LogEuclideanDMP().fit(demo).reproduce(goal=goal)
    flat = EuclideanDMP().fit(log_demo).reproduce(goal=spectral(goal, np.log))
    expected = spectral(flat, np.exp)
    np.testing.assert_allclose(le, expected, rtol=1e-8)


def test_the_entry_wise_dmp_leaves_the_cone_towards_a_soft_goal(demo):
    """The paper's case: the entry-wise DMP goes indefinite mid-movement; the
    other three stay SPD."""
    profiles = {n: _make(n).fit(demo).reproduce(goal=SOFT_GOAL) for n in CLASSES}
    low = {n: np.linalg.eigvalsh(x)[:, 0] for n, x in profiles.items()}
    indefinite = low["euclidean-dmp"] <= 0
    assert indefinite.mean() > 0.5
    first = int(np.argmax(indefinite))
    assert 0 < first < 200
    assert not indefinite[-1]
    for n in ("spd-dmp", "cholesky-dmp", "log-euclidean-dmp"):
        assert np.all(low[n] > 0), n
    # the reproduction is returned as computed, symmetric
    x = profiles["euclidean-dmp"]
    np.testing.assert_array_equal(x, np.swapaxes(x, -1, -2))


def test_euclidean_act_raises_the_environment_error_before_the_environment(demo):
    dmp = EuclideanDMP().fit(demo)
    dmp.reset(dt=0.01, goal=SOFT_GOAL)
    offline = dmp.reproduce(goal=SOFT_GOAL)
    first = int(np.argmax(np.linalg.eigvalsh(offline)[:, 0] <= 0))
    for _ in range(first):
        dmp.act()
    with pytest.raises(ValueError, match=f"step {first} .*action must be positive definite") as e:
        dmp.act()
    assert "project=True" in str(e.value)
    # the message quotes the environment's own check
    with pytest.raises(ValueError) as env_error:
        SPDSpace(2, 10.0, 1000.0).check(offline[first])
    assert str(env_error.value).split(" (wrap")[0] in str(e.value)


@pytest.mark.parametrize("floor", [1e-8, 10.0])
def test_euclidean_act_projects_and_counts(demo, floor):
    dmp = EuclideanDMP(project=True, min_eig=floor).fit(demo)
    dmp.reset(dt=0.01, goal=SOFT_GOAL)
    online = np.array([dmp.act() for _ in range(demo.n_samples)])
    offline = dmp.reproduce(goal=SOFT_GOAL)
    bad = np.linalg.eigvalsh(offline)[:, 0] <= 0
    assert dmp.n_projected_ == bad.sum() > 0
    assert np.all(mf.is_spd(online))
    assert np.linalg.eigvalsh(online[bad])[:, 0].min() == pytest.approx(floor)
    np.testing.assert_allclose(online[~bad], offline[~bad], rtol=1e-12, atol=1e-9)
    dmp.reset(dt=0.01)
    assert dmp.n_projected_ == 0


def test_euclidean_bad_projection_parameters(demo):
    with pytest.raises(ValueError, match="project must be True or False"):
        EuclideanDMP(project="yes").fit(demo)
    with pytest.raises(ValueError, match="min_eig"):
        EuclideanDMP(min_eig=0.0).fit(demo)


@given(st.integers(0, 2**31 - 1))
def test_the_representations_keep_what_they_promise(seed):
    """Any SPD goal and start: the Log-Euclidean DMP stays SPD, the Cholesky DMP
    semi-definite, the entry-wise DMP symmetric; all reach the goal."""
    rng = np.random.default_rng(seed)
    space = SPDSpace(2, 10.0, 1000.0, seed=rng)
    goal, start = space.sample(), space.sample()
    t = 0.01 * np.arange(600)
    for name, fitted in _FITTED.items():
        out = fitted.reproduce(t, goal=goal, start=start)
        low = np.linalg.eigvalsh(out)[:, 0]
        if name == "log-euclidean-dmp":
            assert np.all(mf.is_spd(out))
        if name == "cholesky-dmp":
            assert low.min() >= -1e-9 * np.abs(out).max()
        np.testing.assert_array_equal(out, np.swapaxes(out, -1, -2))
        assert mf.log_euclidean(out[-1], goal) < 1e-3


def test_several_demonstrations_fit_like_one(name, demo):
    single = _make(name).fit(demo)
    joint = _make(name).fit([demo, demo])
    # (the ridge term weighs half as much against a doubled Gram matrix)
    expected = single.reproduce()
    np.testing.assert_allclose(joint.reproduce(), expected, rtol=1e-8,
                               atol=1e-8 * np.abs(expected).max())
    np.testing.assert_allclose(joint.goal_, single.goal_, rtol=1e-10)


def test_cholesky_output_is_never_indefinite(demo):
    goals = mf.random_spd(2, (10,), rng=11, cond=100.0, scale=30.0)
    out = CholeskyDMP().fit(demo).reproduce(goal=goals)
    assert np.linalg.eigvalsh(out).min() >= -1e-9 * np.abs(out).max()


def test_every_baseline_is_a_registered_goal_switching_policy():
    assert set(CLASSES) <= set(DMP_NAMES)
    for name in BASELINES:
        cls = CLASSES[name]
        assert registry.entry(name).policy_class is cls
        assert cls.method == name
        assert cls.supports_goal_switching
        assert not inspect.isabstract(cls)
    assert methods.label("euclidean-dmp") == "Euclidean DMP"
    assert methods.label("cholesky-dmp") == "Cholesky DMP"
    assert methods.label("log-euclidean-dmp") == "Log-Euclidean DMP"


def test_the_benchmark_of_the_four_dmps(capsys):
    from evaluation.bench.baselines import bench_baselines

    table = bench_baselines(repeat=1, batch=2)
    assert list(table["method"]) == ["spd-dmp", "euclidean-dmp", "cholesky-dmp",
                                     "log-euclidean-dmp"]
    assert (table["error_mean"] <= 1e-4).all()
    assert (table[["fit_ms", "reproduce_ms", "batch_2_ms", "act_400_ms"]] > 0).all().all()
    assert "fit <= 2 ms" in capsys.readouterr().out


def test_step_size_warning_points_at_the_callers_line(fitted):
    """The shared check warns from reproduce and reset with the caller's file and line."""
    coarse = np.linspace(0.0, fitted.tau_, 38)  # dt / tau = 1/37, beyond the stable step
    for call in (lambda: fitted.reproduce(coarse), lambda: fitted.reset(dt=fitted.tau_ / 37)):
        with pytest.warns(methods.StepSizeWarning, match="dt / tau = 0.027 exceeds") as caught:
            call()
        assert [w.filename for w in caught] == [__file__]
