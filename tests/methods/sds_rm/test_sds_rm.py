"""Tests of SDS-RM: the GMR diffeomorphism, stability, the Policy contract, persistence."""

import json
import zipfile

import numpy as np
import pytest
from scipy.stats import multivariate_normal

import methods
from methods.base import METADATA_KEY, NotFittedError
from methods.sds_rm import SDSRM
from methods.sds_rm import numerics as nx
from spd_envs import Demonstration
from spd_envs.manifold import (
    exp_map,
    is_spd,
    log_euclidean,
    mat,
    random_spd,
    sqrtm,
)

GOAL = random_spd(2, rng=3, cond=4.0, scale=2.0)


def _demos(n_demos=3, n=200, seed=0):
    """Curved approaches to GOAL from nearby starts, in whitened coordinates."""
    rng = np.random.default_rng(seed)
    u = np.linspace(0.0, 1.0, n)
    root = sqrtm(GOAL)
    out = []
    for _ in range(n_demos):
        start = np.array([0.8, -0.5, 0.6]) + 0.1 * rng.standard_normal(3)
        bend = np.array([0.0, 0.6, -0.3]) + 0.05 * rng.standard_normal(3)
        y = (1 - u)[:, None] ** 2 * (start + np.sin(np.pi * u)[:, None] * bend)
        X = exp_map(GOAL, root @ mat(y) @ root)
        out.append(Demonstration(t=0.01 * np.arange(n), X=X))
    return out


@pytest.fixture(scope="module")
def demos():
    return _demos()


@pytest.fixture(scope="module")
def model(demos):
    return SDSRM(n_components=5, subsample=5).fit(demos)


# ---------------------------------------------------------------- the GMR


def test_registered_and_autonomous():
    assert "sds-rm" in methods.available()
    assert isinstance(methods.make("sds-rm-4"), SDSRM)
    assert methods.make("sds-rm-4").n_components == 4
    assert methods.label("sds-rm") == "SDS-RM"
    assert SDSRM.autonomous is True and SDSRM.supports_goal_switching is True


def test_gmr_matches_an_independent_computation(model):
    rng = np.random.default_rng(1)
    # near the components, where the densities do not underflow
    x = model.means_[:, :3] + 0.01 * rng.standard_normal((5, 3))
    d = 3
    mu, cov, pri = model.means_, model.covariances_, model.priors_
    dens = np.stack(
        [p * multivariate_normal(m[:d], c[:d, :d]).pdf(x) for p, m, c in zip(pri, mu, cov)], 1
    )
    h = dens / dens.sum(1, keepdims=True)
    cond = np.stack(
        [
            m[d:] + (c[d:, :d] @ np.linalg.solve(c[:d, :d], (x - m[:d]).T)).T
            for m, c in zip(mu, cov)
        ],
        1,
    )
    expected = np.einsum("bk,bki->bi", h, cond)
    y, _ = nx.conditional(x, model._forward)
    np.testing.assert_allclose(y, expected, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(model.diffeomorphism(x), expected - model._offset, atol=1e-12)


@pytest.mark.parametrize("residual", [False, True])
def test_jacobian_matches_finite_differences(demos, residual):
    m = SDSRM(n_components=5, subsample=5, residual=residual).fit(demos)
    rng = np.random.default_rng(2)
    points = np.vstack([0.4 * rng.standard_normal((5, 3)), 3.0 * rng.standard_normal((2, 3))])
    _, jac = m.diffeomorphism(points, jacobian=True)
    eps = 1e-6
    for b, x in enumerate(points):
        fd = np.stack(
            [
                (m.diffeomorphism(x + eps * e) - m.diffeomorphism(x - eps * e)) / (2 * eps)
                for e in np.eye(3)
            ],
            axis=1,
        )
        np.testing.assert_allclose(jac[b], fd, rtol=1e-5, atol=1e-6)


def test_origin_is_fixed_and_last_component_pinned(model):
    np.testing.assert_allclose(model.diffeomorphism(np.zeros(3)), 0.0, atol=1e-15)
    np.testing.assert_array_equal(model.means_[-1], 0.0)


def test_fit_is_seeded(demos):
    a = SDSRM(n_components=5, subsample=5, random_state=4).fit(demos)
    b = SDSRM(n_components=5, subsample=5, random_state=4).fit(demos)
    np.testing.assert_array_equal(a.means_, b.means_)


def test_newton_inverse(demos):
    m = SDSRM(n_components=5, subsample=5, start_state="inverse").fit(demos)
    y = 0.5 * np.array([0.8, -0.5, 0.6])
    s, r = m._base_state(y)
    np.testing.assert_allclose(m.diffeomorphism(s) + r, y, atol=1e-12)
    assert np.linalg.norm(r) < 1e-10


# ---------------------------------------------------------------- reproduction


def test_reproduces_the_demonstrations(model, demos):
    errors = [np.mean(log_euclidean(model.reproduce(d.t, start=d.X[0]), d.X)) for d in demos]
    distances = [np.mean(log_euclidean(d.X, GOAL)) for d in demos]
    assert max(errors) < 0.15 * min(distances)


def test_dense_end_keeps_the_last_samples():
    every_5th = np.r_[np.arange(0, 200, 5), 199]
    np.testing.assert_array_equal(
        SDSRM(subsample=5, dense_end=0.0)._pair_indices(200), every_5th
    )
    np.testing.assert_array_equal(
        SDSRM(subsample=5, dense_end=0.1)._pair_indices(200),
        np.union1d(every_5th, np.arange(180, 200)),
    )


def test_remainder_decays_at_its_own_rate(demos):
    slow = SDSRM(n_components=3, remainder_decay=1.0).fit(demos)
    fast = SDSRM(n_components=3, remainder_decay=4.0).fit(demos)
    x0 = demos[0].X[0]
    t = np.array([0.0, 1.0])
    for m, c in ((slow, 1.0), (fast, 4.0)):
        inv_root = np.linalg.inv(sqrtm(m.goal_))
        s0, r0 = m._base_state(_whitened(x0, inv_root))
        assert np.linalg.norm(r0) > 1e-3  # the start is not on the map's image
        expected = m.diffeomorphism(np.exp(-m.gain_) * s0) + np.exp(-c * m.gain_) * r0
        np.testing.assert_allclose(_whitened(m.reproduce(t, start=x0)[1], inv_root), expected,
                                   atol=1e-8)


def test_tangent_velocity_is_the_rollout_derivative(model, demos):
    t = np.array([0.0, 1e-6])
    X = model.reproduce(t, start=demos[0].X[0])
    inv = np.linalg.inv(sqrtm(GOAL))
    y = [_whitened(x, inv) for x in X]
    np.testing.assert_allclose(
        model.tangent_velocity(X[0]), (y[1] - y[0]) / 1e-6, rtol=1e-4, atol=1e-5
    )


def _whitened(x, inv_root):
    w, v = np.linalg.eigh(inv_root @ x @ inv_root)
    s = (v * np.log(w)) @ v.T
    return np.array([s[0, 0], s[1, 1], np.sqrt(2) * s[0, 1]])


def _random_starts(demos, count, seed):
    """Eigenvalues log-uniform within twice the data's range, Haar orientations."""
    eig = np.concatenate([np.linalg.eigvalsh(d.X) for d in demos]).ravel()
    lo, hi = eig.min() / 2.0, 2.0 * eig.max()
    rng = np.random.default_rng(seed)
    w = np.exp(rng.uniform(np.log(lo), np.log(hi), (count, 2)))
    angle = rng.uniform(0, np.pi, count)
    c, s = np.cos(angle), np.sin(angle)
    rot = np.stack([np.stack([c, -s], -1), np.stack([s, c], -1)], -2)
    return (rot * w[:, None, :]) @ np.swapaxes(rot, 1, 2)


@pytest.mark.parametrize("start_state", ["identity", "inverse"])
def test_reaches_the_goal_from_200_random_starts(demos, start_state):
    m = SDSRM(n_components=5, subsample=5, start_state=start_state).fit(demos)
    starts = _random_starts(demos, 200, seed=5)
    t = np.linspace(0.0, 6.0 * demos[0].t[-1], 300)
    X = m.reproduce(t, start=starts)
    assert X.shape == (200, 300, 2, 2)
    assert np.all(is_spd(X))
    np.testing.assert_allclose(X, np.swapaxes(X, -1, -2), atol=0)
    initial = log_euclidean(starts, GOAL)
    final = log_euclidean(X[:, -1], GOAL)
    assert np.all(final <= 1e-3 * initial)


def test_recovers_from_a_perturbation(model, demos):
    dt = 0.01
    model.reset(dt=dt, start=demos[0].X[0])
    rng = np.random.default_rng(6)
    out = []
    for k in range(2500):
        if k == 100:
            model.set_state(random_spd(2, rng=rng, cond=20.0, scale=0.3))
        out.append(model.act())
    out = np.array(out)
    assert np.all(is_spd(out))
    assert log_euclidean(out[-1], GOAL) <= 1e-3 * log_euclidean(out[100], GOAL)


def test_online_matches_reproduce(model, demos):
    dt, n = 0.01, 150
    model.reset(dt=dt, start=demos[1].X[0])
    online = np.array([model.act() for _ in range(n)])
    np.testing.assert_allclose(
        online, model.reproduce(dt * np.arange(n), start=demos[1].X[0]), atol=1e-10
    )


def test_new_goal_moves_the_attractor(model, demos):
    new = random_spd(2, rng=7, cond=3.0, scale=4.0)
    t = np.linspace(0, 12.0 * demos[0].t[-1], 200)
    X = model.reproduce(t, start=demos[0].X[0], goal=new)
    np.testing.assert_allclose(X[0], demos[0].X[0], atol=1e-12)
    assert log_euclidean(X[-1], new) < 1e-3 * log_euclidean(X[0], new)
    # the same shape relative to the goal: congruence by new^{1/2} GOAL^{-1/2}
    a = sqrtm(new) @ np.linalg.inv(sqrtm(GOAL))
    moved = model.reproduce(t, start=a @ demos[0].X[0] @ a.T, goal=new)
    base = model.reproduce(t, start=demos[0].X[0])
    np.testing.assert_allclose(moved, a @ base @ a.T, rtol=1e-8, atol=1e-10)


def test_goal_switch_offline_and_online_agree(model, demos):
    new = random_spd(2, rng=8, cond=3.0, scale=4.0)
    dt, n, k = 0.05, 500, 24
    X = model.reproduce(dt * np.arange(n), start=demos[0].X[0], goal_switch=(k * dt, new))
    model.reset(dt=dt, start=demos[0].X[0])
    online = []
    for i in range(n):
        if i == k:
            model.set_goal(new)
        online.append(model.act())
    np.testing.assert_allclose(np.array(online), X, atol=1e-9)
    assert log_euclidean(X[-1], new) < 1e-3 * log_euclidean(X[k], new)
    np.testing.assert_allclose(
        X[:k], model.reproduce(dt * np.arange(k), start=demos[0].X[0]), atol=1e-12
    )


# ---------------------------------------------------------------- persistence


def test_save_load_roundtrip(model, demos, tmp_path):
    path = tmp_path / "sds.npz"
    model.save(path)
    loaded = methods.load(path)
    assert isinstance(loaded, SDSRM) and loaded.get_params() == model.get_params()
    np.testing.assert_array_equal(
        loaded.reproduce(start=demos[2].X[0]), model.reproduce(start=demos[2].X[0])
    )


def _rewrite(src, dst, **changes):
    with np.load(src, allow_pickle=False) as data:
        arrays = {k: data[k] for k in data.files}
    arrays.update(changes)
    with open(dst, "wb") as fh:
        np.savez(fh, **arrays)


@pytest.mark.parametrize(
    "change, match",
    [
        ({"priors_": np.full(5, 0.5)}, "priors_"),
        ({"means_": np.zeros((5, 5))}, "means_"),
        ({"covariances_": -np.ones((5, 6, 6))}, "covariances_"),
        ({"gain_": np.array(-1.0)}, "gain_"),
        ({"goal_": np.eye(3)}, "start_"),
    ],
)
def test_load_validates(model, tmp_path, change, match):
    path = tmp_path / "sds.npz"
    model.save(path)
    bad = tmp_path / "bad.npz"
    _rewrite(path, bad, **change)
    with pytest.raises(ValueError, match=match):
        methods.load(bad)


def test_load_rejects_bad_params(model, tmp_path):
    path = tmp_path / "sds.npz"
    model.save(path)
    with np.load(path, allow_pickle=False) as data:
        meta = json.loads(str(data[METADATA_KEY][()]))
    meta["params"]["start_state"] = "nearest"
    bad = tmp_path / "bad.npz"
    _rewrite(path, bad, **{METADATA_KEY: np.array(json.dumps(meta))})
    with pytest.raises(ValueError, match="start_state"):
        methods.load(bad)
    assert zipfile.is_zipfile(bad)


# ---------------------------------------------------------------- bad input


@pytest.mark.parametrize(
    "params, match",
    [
        ({"n_components": 0}, "n_components"),
        ({"gain": -1.0}, "gain"),
        ({"subsample": 0}, "subsample"),
        ({"reg_covar": 0.0}, "reg_covar"),
        ({"random_state": 1.5}, "random_state"),
        ({"start_state": "zero"}, "start_state"),
        ({"residual": "yes"}, "residual"),
        ({"n_components": 500}, "training pairs"),
        ({"dense_end": 1.5}, "dense_end"),
        ({"dense_end": True}, "dense_end"),
        ({"remainder_decay": 0.0}, "remainder_decay"),
    ],
)
def test_bad_hyper_parameters(demos, params, match):
    with pytest.raises(ValueError, match=match):
        SDSRM(**params).fit(demos)


def test_bad_calls(model):
    with pytest.raises(NotFittedError):
        SDSRM().reproduce()
    with pytest.raises(ValueError, match="start must have shape"):
        model.reproduce(start=np.eye(3))
    with pytest.raises(ValueError, match="start"):
        model.reproduce(start=-np.eye(2))
    with pytest.raises(ValueError, match="goal_switch"):
        model.reproduce(goal_switch=(np.nan, GOAL))
    with pytest.raises(ValueError, match="x must be"):
        model.diffeomorphism(np.zeros(4))
    fresh = SDSRM(n_components=5, subsample=5).fit(_demos(2, 50))
    with pytest.raises(RuntimeError, match="reset"):
        fresh.act()
