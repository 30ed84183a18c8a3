"""Tests of the transfer blend: the maps, the leave-one-out errors, the weights, the contract."""

import copy

import numpy as np
import pytest
from blend_curves import BASE, GOAL, U, demo_of, rotation
from helpers import corrupted_save
from hypothesis import given
from hypothesis import strategies as st

import methods
from evaluation.rlasa_protocols import monotone_pairing
from methods.blends.transfer import MAPS, TransferBlend, transfer
from spd_envs.manifold import exp_map, is_spd, log_euclidean, mat, random_spd, sqrtm

OFFSETS = np.array([[0.0, 0.0, 0.0], [0.4, -0.3, 0.2], [-0.3, 0.5, 0.1], [0.2, 0.3, -0.4],
                    [0.1, -0.2, 0.3]])


def _shifted(offset):
    """The base curve with a start offset fading as (1 - u): the "shift" map is exact."""
    return BASE + np.outer(1.0 - U, offset)


def _min_norm_family(start):
    """The base curve under I + (s - b0) b0^T / |b0|^2: the "min-norm" map from the base."""
    b0 = BASE[0]
    return BASE @ (np.eye(3) + np.outer(start - b0, b0) / (b0 @ b0)).T


def _varied():
    """Four demonstrations of different shapes and starts (no map transfers exactly)."""
    return [_shifted(OFFSETS[1]), BASE @ rotation(0.5).T, 1.3 * BASE @ rotation(-0.4).T,
            _shifted(OFFSETS[3]) * np.array([1.0, 0.7, 1.2])]


vectors = st.lists(st.floats(-3, 3), min_size=4, max_size=4).map(np.array).filter(
    lambda v: np.linalg.norm(v) > 1e-2)


# ---------------------------------------------------------------------- the maps


def _matrix_of(kind, a, y0):
    """The linear map ``transfer`` applies, read off the images of the unit vectors."""
    n = a.size
    curve = np.vstack([a, np.eye(n), np.zeros(n)])
    return transfer(curve, y0, np.linspace(0.0, 1.0, n + 2), kind)[1:n + 1].T


@given(vectors, vectors, st.integers(0, 2**31 - 1))
def test_min_norm_is_the_map_nearest_the_identity_taking_a_to_y0(a, y0, seed):
    A = _matrix_of("min-norm", a, y0)
    np.testing.assert_allclose(A @ a, y0, atol=1e-9 * (1 + np.linalg.norm(y0)))
    # the least-norm solution B of B a = y0 - a, by the pseudo-inverse
    ref = np.eye(4) + np.outer(y0 - a, np.linalg.pinv(a[None, :])[:, 0])
    np.testing.assert_allclose(A, ref, atol=1e-9 * (1 + np.linalg.norm(A)))
    # every other map with A' a = y0 is A + N, N a = 0, and is no nearer the identity
    rng = np.random.default_rng(seed)
    null = np.eye(4) - np.outer(a, a) / (a @ a)
    best = np.linalg.norm(A - np.eye(4))
    for _ in range(5):
        N = rng.normal(size=(4, 4)) @ null
        assert np.linalg.norm(A + N - np.eye(4)) >= best - 1e-9


@pytest.mark.parametrize("kind", MAPS)
def test_every_map_starts_at_y0_and_keeps_the_goal(kind):
    rng = np.random.default_rng(3)
    phase = np.sort(np.r_[0.0, rng.uniform(size=40), 1.0])  # an uneven phase grid
    curve = _path_on(phase)
    y0 = np.array([-0.4, 0.9, 0.3])
    out = transfer(curve, y0, phase, kind)
    assert out.shape == curve.shape
    np.testing.assert_allclose(out[0], y0, atol=1e-12)
    if kind == "shift":
        np.testing.assert_allclose(out, curve + np.outer(1 - phase, y0 - curve[0]), atol=1e-14)
        np.testing.assert_allclose(out[-1], curve[-1], atol=0)
        moved = curve + 0.1  # a curve not ending at the goal keeps its own end
        np.testing.assert_allclose(transfer(moved, y0, phase, kind)[-1], moved[-1], atol=0)
    else:
        np.testing.assert_allclose(out[-1], 0.0, atol=0)  # the goal is a fixed point
        A = _matrix_of(kind, curve[0], y0)
        np.testing.assert_allclose(out, curve @ A.T, atol=1e-12)


def _path_on(phase):
    return np.stack([np.cos(2 * phase) * (1 - phase), np.sin(3 * phase) * (1 - phase),
                     0.5 * (1 - phase) ** 2], 1)


@given(vectors, vectors)
def test_similarity_map_is_a_scaled_rotation(a, y0):
    A = _matrix_of("similarity", a, y0)
    k = np.linalg.norm(y0) / np.linalg.norm(a)
    np.testing.assert_allclose(A @ a, y0, atol=1e-9 * (1 + np.linalg.norm(y0)))
    np.testing.assert_allclose(A.T @ A, k**2 * np.eye(4), atol=1e-9 * (1 + k**2))


def test_unknown_kind_names_kind():
    with pytest.raises(ValueError, match=r"kind must be one of \['min-norm', 'shift', 'simil"):
        transfer(BASE, BASE[0], U, "affine")


def test_transfer_refuses_bad_arrays_naming_them():
    with pytest.raises(ValueError, match=r"y0 and phase must have shapes \(3,\) and \(150,\)"):
        transfer(BASE, BASE[0, :2], U, "shift")
    with pytest.raises(ValueError, match="y0 and phase"):
        transfer(BASE, BASE[0], U[:-1], "min-norm")
    with pytest.raises(ValueError, match="curve must be finite"):
        transfer(np.where(U[:, None] > 0.5, np.nan, BASE), BASE[0], U, "shift")
    with pytest.raises(ValueError, match="y0 must be an array of real numbers"):
        transfer(BASE, BASE[0] + 0j, U, "shift")
    with pytest.raises(ValueError, match="curve starts at the goal, so the 'min-norm' map"):
        transfer(BASE - BASE[0], BASE[0], U, "min-norm")
    np.testing.assert_allclose(transfer(BASE - BASE[0], BASE[0], U, "shift")[0], BASE[0])


# ---------------------------------------------------------------------- registry


def test_registered():
    assert "transfer-blend" in methods.available()
    assert isinstance(methods.make("transfer-blend"), TransferBlend)
    assert methods.label("transfer-blend") == "Transfer blend"
    assert issubclass(TransferBlend, methods.StartConditionedMean)


# ---------------------------------------------------------------------- fitted arrays


def _similarity_matrix(a, b):
    """Rotation in the plane of a and b taking a's direction to b's, times |b| / |a|."""
    ua = a / np.linalg.norm(a)
    w = b - (b @ ua) * ua
    v = w / np.linalg.norm(w)  # a and b are never parallel in these tests
    cos, sin = (b @ ua) / np.linalg.norm(b), np.linalg.norm(w) / np.linalg.norm(b)
    rot = (np.eye(a.size) + sin * (np.outer(v, ua) - np.outer(ua, v))
           + (cos - 1) * (np.outer(ua, ua) + np.outer(v, v)))
    return np.linalg.norm(b) / np.linalg.norm(a) * rot


def _carried(kind, y, y0):
    a = y[0]
    if kind == "min-norm":
        return y @ (np.eye(3) + np.outer(y0 - a, a) / (a @ a)).T
    if kind == "shift":
        return y + (1.0 - U)[:, None] * (y0 - a)
    return y @ _similarity_matrix(a, y0).T


def test_transfer_errors_are_the_leave_one_out_errors():
    ys = _varied()
    model = TransferBlend(maps=("shift", "similarity", "min-norm")).fit([demo_of(y) for y in ys])
    curves = np.stack(ys)
    np.testing.assert_allclose(model.curves_, curves, atol=1e-12)
    np.testing.assert_allclose(model.phase_, U, atol=0)
    scale = curves.reshape(-1, 3).std(axis=0)
    np.testing.assert_allclose(model.pairing_scale_, scale, rtol=1e-10)
    errors = model.transfer_errors_
    assert errors.shape == (3, 4, 4)
    assert np.all(np.isnan(errors[:, np.arange(4), np.arange(4)]))
    for f, kind in enumerate(["shift", "similarity", "min-norm"]):
        for d in range(4):
            for e in range(4):
                if d == e:
                    continue
                c = _carried(kind, curves[d], curves[e][0])
                c = c - U[:, None] * c[-1]  # the end residual, removed as the module does
                pairs = monotone_pairing(c / scale, curves[e] / scale)
                ref = np.mean(np.linalg.norm(curves[e] - c[pairs], axis=1))
                assert errors[f, d, e] == pytest.approx(ref, rel=1e-9, abs=1e-12)
    assert np.all(errors[:, ~np.eye(4, dtype=bool)] > 1e-3)  # nothing transfers exactly here


# ---------------------------------------------------------------------- weights


def test_weights_are_a_distribution_and_flatten_with_huge_bandwidth_and_temperature():
    demos = [demo_of(y) for y in _varied()]
    y0 = np.array([0.5, -0.2, 0.6])
    w = TransferBlend().fit(demos).weights(y0)
    assert w.shape == (2, 4) and np.all(w >= 0)
    assert w.sum() == pytest.approx(1.0, abs=1e-12)
    assert np.ptp(w) > 0.05  # not uniform at the defaults
    # the log-weights are then within ~1e-6 of each other: (r - min r) / (1e6 mean r)
    flat = TransferBlend(bandwidth=1e6, temperature=1e6, maps=MAPS).fit(demos).weights(y0)
    assert flat.shape == (3, 4)
    np.testing.assert_allclose(flat, np.full((3, 4), 1 / 12), rtol=1e-5)


def test_without_retiming_the_blend_is_the_weighted_mean_of_the_carried_demonstrations():
    ys = _varied()
    model = TransferBlend(retime=False).fit([demo_of(y) for y in ys])
    y0 = np.array([0.5, -0.2, 0.6])
    w = model.weights(y0)
    u = model.phase_
    carried = []
    for y in model.curves_:  # the maps written out here, from their formulas
        a = y[0]
        carried.append([y + np.outer(y @ a / (a @ a), y0 - a), y + np.outer(1 - u, y0 - a)])
    expected = np.einsum("df,dfpi->pi", w.T, np.array(carried))
    np.testing.assert_allclose(model.blend(y0), expected, rtol=1e-12, atol=1e-14)
    retimed = TransferBlend().fit([demo_of(y) for y in ys]).blend(y0)
    assert np.max(np.abs(retimed - expected)) > 1e-3  # the default re-times


def test_a_demonstration_is_reproduced_from_its_own_start():
    ys = _varied()
    demos = [demo_of(y) for y in ys]
    model = TransferBlend(bandwidth=0.01).fit(demos)
    # the nearest other start is 0.5 away against a mean start radius 1.2, so the others'
    # log-weights are below -0.5 (0.5 / 0.012)^2 ~ -870 and every map of demonstration 2
    # carries it onto itself: the reproduction is the demonstration up to round-off
    w = model.weights(ys[2][0])
    assert w[:, 2].sum() == pytest.approx(1.0, abs=1e-12)
    X = model.reproduce(demos[2].t, start=demos[2].X[0])
    assert np.max(log_euclidean(X, demos[2].X)) < 1e-10


def test_one_demonstration_is_replayed_and_transferred():
    demo = demo_of(_varied()[1])
    model = TransferBlend().fit(demo)
    assert model.transfer_errors_.shape == (2, 1, 1) and np.isnan(model.transfer_errors_).all()
    np.testing.assert_allclose(model.weights(_varied()[1][0]), np.full((2, 1), 0.5), rtol=1e-12)
    X = model.reproduce(demo.t, start=demo.X[0])
    assert np.max(log_euclidean(X, demo.X)) < 1e-10
    x0 = random_spd(2, rng=9, cond=4.0, scale=4.0)
    X = model.reproduce(demo.t, start=x0)
    np.testing.assert_allclose(X[0], x0, rtol=1e-9, atol=1e-12)
    assert log_euclidean(X[-1], model.goal_) < 1e-10


def test_weights_keep_every_map_when_every_transfer_is_exact():
    twice = [demo_of(_varied()[1])] * 2  # identical: every map carries one onto the other
    model = TransferBlend().fit(twice)
    np.testing.assert_allclose(model.transfer_errors_[:, [0, 1], [1, 0]], 0.0, atol=1e-15)
    np.testing.assert_allclose(model.weights(_varied()[1][0]), np.full((2, 2), 0.25), rtol=1e-12)


# ---------------------------------------------------------------------- behaviour


def test_recovers_a_skill_the_shift_map_transfers_exactly():
    ys = [_shifted(o) for o in OFFSETS]
    demos, test = [demo_of(y) for y in ys[:-1]], demo_of(ys[-1])
    sharp = TransferBlend(temperature=0.05).fit(demos)
    assert np.all(sharp.transfer_errors_[1][~np.eye(4, dtype=bool)] < 1e-12)
    w = sharp.weights(ys[-1][0])
    assert w[1].min() > 1e3 * w[0].max()  # shift candidates above min-norm ones
    X = sharp.reproduce(test.t, start=test.X[0])
    assert np.max(log_euclidean(X, test.X)) < 1e-10  # measured 1.5e-15
    # default temperature: min-norm candidates keep some weight; still far nearer than the
    # start-conditioned mean (measured 5.7e-4 against 6.8e-2)
    err = np.mean(log_euclidean(TransferBlend().fit(demos).reproduce(test.t, start=test.X[0]),
                                test.X))
    mean = methods.StartConditionedMean().fit(demos)
    err_mean = np.mean(log_euclidean(mean.reproduce(test.t, start=test.X[0]), test.X))
    assert err < 0.05 * err_mean


def test_recovers_a_skill_the_min_norm_map_transfers():
    b0 = BASE[0]
    # starts along the base's start direction: A_e A_d^{-1} is then the min-norm map between
    # any two demonstrations, so every transfer is exact
    ray = [_min_norm_family(k * b0) for k in (1.0, 1.4, 0.7, 1.2, 0.85)]
    model = TransferBlend(temperature=0.05).fit([demo_of(y) for y in ray[:-1]])
    assert np.all(model.transfer_errors_[0][~np.eye(4, dtype=bool)] < 1e-12)
    test = demo_of(ray[-1])
    w = model.weights(ray[-1][0])
    assert w[0].min() > 1e3 * w[1].max()
    assert np.max(log_euclidean(model.reproduce(test.t, start=test.X[0]), test.X)) < 1e-10
    # general starts: the map is exact only from the base curve itself (A_d = I), which
    # then dominates; measured max error 6.8e-5 (sharp), mean 3.5e-3 (default) vs 3.9e-2
    general = [_min_norm_family(b0 + o) for o in OFFSETS]
    demos, test = [demo_of(y) for y in general[:-1]], demo_of(general[-1])
    sharp = TransferBlend(temperature=0.05).fit(demos)
    w = sharp.weights(general[-1][0])
    assert w[0].sum() > 0.99 and w[0, 0] > 0.9
    assert np.max(log_euclidean(sharp.reproduce(test.t, start=test.X[0]), test.X)) < 1e-3
    err = np.mean(log_euclidean(TransferBlend().fit(demos).reproduce(test.t, start=test.X[0]),
                                test.X))
    mean = methods.StartConditionedMean().fit(demos)
    err_mean = np.mean(log_euclidean(mean.reproduce(test.t, start=test.X[0]), test.X))
    assert err < 0.2 * err_mean


# ---------------------------------------------------------------------- the contract


@pytest.fixture(scope="module")
def fitted():
    return TransferBlend(bandwidth=0.5).fit([demo_of(y) for y in _varied()])


def test_starts_at_the_start_ends_at_the_goal_and_is_spd(fitted):
    for x0 in list(random_spd(2, 15, rng=8, cond=10.0, scale=5.0)):
        X = fitted.reproduce(np.linspace(0, 3.0, 200), start=x0)
        assert np.all(is_spd(X))
        np.testing.assert_allclose(X[0], x0, rtol=1e-9, atol=1e-12)
        assert log_euclidean(X[-1], fitted.goal_) < 1e-10
    X = fitted.reproduce(np.linspace(0, 3.0, 200), start=fitted.goal_)
    assert np.all(is_spd(X))
    assert np.max(log_euclidean(X, fitted.goal_)) < 1e-10


def test_the_skill_shrinks_to_the_goal_with_the_start(fitted):
    # near the goal the maps alone give a full-size excursion (the min-norm map tends to
    # a projection); the scaled blend's excursion is proportional to the start's distance
    root = sqrtm(fitted.goal_)
    direction = np.array([0.3, -0.2, 0.5])
    excursions = []
    for size in (1e-8, 1e-5, 1e-3):
        x0 = exp_map(fitted.goal_, root @ mat(size * direction) @ root)
        X = fitted.reproduce(np.linspace(0, 3.0, 200), start=x0)
        excursions.append(np.max(log_euclidean(X, fitted.goal_)) / log_euclidean(x0, fitted.goal_))
    # the same shape at every scale (measured: 3.77 times the start's distance), so a
    # start 1e-8 from the goal stays within 4e-8 of it
    np.testing.assert_allclose(excursions, excursions[0], rtol=1e-3)
    assert excursions[0] < 10.0
    far = fitted.reproduce(np.linspace(0, 3.0, 200), start=random_spd(2, rng=8, cond=10.0,
                                                                      scale=5.0))
    assert np.max(log_euclidean(far, fitted.goal_)) > 0.1


def test_round_off_transfer_errors_do_not_weigh():
    # straight lines to the goal: every map carries one onto another exactly, so the
    # errors are round-off, and with a huge bandwidth every candidate weighs the same
    ys = [np.outer(1.0 - U, s) for s in ([0.5, 0.2, 0.1], [0.3, 0.6, -0.2], [-0.4, 0.3, 0.5])]
    model = TransferBlend(bandwidth=1e6, maps=MAPS).fit([demo_of(y) for y in ys])
    assert np.nanmax(model.transfer_errors_) < 1e-12
    np.testing.assert_allclose(model.weights(ys[0][0]), np.full((3, 3), 1 / 9), rtol=1e-9)


def test_new_goal_online_and_save_load(fitted, tmp_path):
    model = copy.deepcopy(fitted)
    model.maps = ["shift", "similarity"]
    model.fit([demo_of(y) for y in _varied()])
    x0 = random_spd(2, rng=3, cond=4.0, scale=4.0)
    new_goal = random_spd(2, rng=4, cond=2.0, scale=3.0)
    X = model.reproduce(U * 3.0, start=x0, goal=new_goal)
    assert log_euclidean(X[-1], new_goal) < 1e-10
    # congruence: the same shape relative to the goal as the reproduction at the old goal
    # from the congruent start
    move = sqrtm(new_goal) @ np.linalg.inv(sqrtm(model.goal_))
    old = model.reproduce(U * 3.0, start=np.linalg.inv(move) @ x0 @ np.linalg.inv(move).T)
    np.testing.assert_allclose(X, move @ old @ move.T, rtol=1e-9, atol=1e-10)
    model.reset(dt=U[1] * 3.0, start=x0, goal=new_goal)
    online = np.stack([model.act() for _ in U])
    np.testing.assert_allclose(online, X, rtol=1e-9, atol=1e-12)
    path = tmp_path / "transfer.npz"
    model.save(path)
    loaded = methods.load(path)
    assert isinstance(loaded, TransferBlend) and loaded.bandwidth == 0.5
    assert list(loaded.maps) == ["shift", "similarity"]
    np.testing.assert_array_equal(loaded.transfer_errors_, model.transfer_errors_)
    np.testing.assert_allclose(loaded.reproduce(U * 3.0, start=x0, goal=new_goal), X, atol=0)


def test_editing_the_curves_changes_the_output(fitted):
    model = copy.deepcopy(fitted)
    x0 = random_spd(2, rng=5, cond=4.0, scale=4.0)
    before = model.reproduce(start=x0)
    model.curves_ = model.curves_ * np.array([1.0, 1.0, 1.5])  # assigned
    assigned = model.reproduce(start=x0)
    assert np.max(log_euclidean(assigned, before)) > 1e-2
    model.curves_[:, :, 0] *= 0.5  # in place
    edited = model.reproduce(start=x0)
    assert np.max(log_euclidean(edited, assigned)) > 1e-2
    # and the output after the in-place edit is what an empty cache computes
    fresh = copy.deepcopy(model)
    fresh._cache = None
    np.testing.assert_allclose(fresh.reproduce(start=x0), edited, atol=0)


@pytest.mark.parametrize("params, match", [
    ({"bandwidth": 0.0}, "bandwidth"),
    ({"bandwidth": np.nan}, "bandwidth"),
    ({"temperature": -1.0}, "temperature"),
    ({"maps": "shift"}, "maps must be a sequence of names, not the string 'shift'"),
    ({"maps": ["shift", "affine"]}, r"maps must be distinct .*unknown: \['affine'\]"),
    ({"maps": ["shift", "shift"]}, "maps must be distinct"),
    ({"maps": []}, "maps must be distinct"),
    ({"maps": None}, "maps must be a list or tuple of names.*found NoneType"),
    ({"maps": iter(["shift"])}, "maps must be a list or tuple of names.*found list_iterator"),
    ({"retime": 1}, "retime must be True or False"),
    ({"n_align": 1}, "n_align"),
    ({"n_align": 2.5}, "n_align"),
    ({"n_phase": 1}, "n_phase"),
])
def test_bad_hyper_parameters_name_the_argument(params, match):
    demos = [demo_of(y) for y in _varied()[:2]]
    with pytest.raises(ValueError, match=match):
        TransferBlend(**params).fit(demos)


def test_bad_demonstrations_and_goal_switch(fitted):
    with pytest.raises(ValueError, match=r"demos\[1\] starts at the demonstrations' mean goal"):
        TransferBlend().fit([demo_of(BASE), demo_of(0 * BASE)])
    with pytest.raises(methods.GoalSwitchingNotSupported, match="goal_switch"):
        fitted.reproduce(goal_switch=(1.0, GOAL))
    with pytest.raises(ValueError, match="start"):
        fitted.reproduce(start=np.eye(3))


def _corrupted(fitted, tmp_path, **arrays):
    return corrupted_save(fitted, tmp_path / "transfer.npz", **arrays)


def _negative_off_diagonal(f):
    errors = f.transfer_errors_.copy()
    errors[1, 0, 2] = -0.1
    return errors


@pytest.mark.parametrize("change, match", [
    (lambda f: {"transfer_errors_": f.transfer_errors_[:, :3, :3]},
     r"transfer_errors_ must have shape \(2, 4, 4\)"),
    (lambda f: {"transfer_errors_": f.transfer_errors_[:1]},
     r"transfer_errors_ must have shape \(2, 4, 4\)"),
    (lambda f: {"transfer_errors_": _negative_off_diagonal(f)}, "transfer_errors_ must have"),
    (lambda f: {"transfer_errors_": np.nan * f.transfer_errors_}, "transfer_errors_ must have"),
    (lambda f: {"pairing_scale_": -f.pairing_scale_}, "pairing_scale_ must hold 3 positive"),
    (lambda f: {"pairing_scale_": f.pairing_scale_[:2]}, "pairing_scale_ must hold 3 positive"),
    (lambda f: {"curves_": f.curves_[:, :-1]}, r"curves_ must be a finite array"),
])
def test_bad_files_are_refused_at_load(fitted, tmp_path, change, match):
    path = _corrupted(fitted, tmp_path, **change(fitted))
    with pytest.raises(ValueError, match=match):
        methods.load(path)


def test_an_n_align_that_would_not_fit_in_memory_is_refused_up_front():
    with pytest.raises(ValueError, match="n_align must be an integer >= 2 and <= 16384"):
        TransferBlend(n_align=10**6).fit(demo_of(BASE))
