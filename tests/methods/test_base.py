"""Tests of the Policy interface: parameters, persistence and the registry."""

from __future__ import annotations

import json
import zipfile

import numpy as np
import pytest

import methods
from methods import GoalSwitchingNotSupported, NotFittedError, Policy, as_demonstrations
from methods.base import FILE_FORMAT, FORMAT_VERSION, METADATA_KEY
from spd_envs import Demonstration
from spd_envs.manifold import expm, logm


class MeanPolicy(Policy):
    """A minimal policy for the tests: the demonstration's Log-Euclidean mean."""

    method = "_test_mean"
    _fitted_attributes = ("mean_", "t_", "count_")

    def __init__(self, scale: float = 1.0, *, label: str = "x") -> None:
        self.scale = scale
        self.label = label

    def fit(self, demos):
        items = as_demonstrations(demos)
        logs = np.concatenate([logm(d.X) for d in items])
        self.mean_ = self.scale * expm(logs.mean(axis=0))
        self.t_ = items[0].t.copy()
        self.count_ = len(items)
        self._restore()
        return self

    def _restore(self) -> None:
        if np.shape(self.mean_)[-1] != np.shape(self.mean_)[-2]:
            raise ValueError("mean_ must be square")
        self.restored_ = True

    def reproduce(self, t=None, *, goal=None, goal_switch=None):
        self._check_fitted()
        if goal_switch is not None:
            self._refuse_goal_switching("goal_switch")
        grid = self.t_ if t is None else np.asarray(t)
        return np.broadcast_to(self.mean_, (len(grid),) + self.mean_.shape).copy()

    def reset(self, *, dt, goal=None):
        self._check_fitted()

    def act(self, observation=None):
        return self.mean_.copy()


@pytest.fixture(autouse=True)
def registered(isolated_registries):
    """MeanPolicy registered (save and load find classes there), for this module only."""
    methods.register("test-mean", MeanPolicy)


@pytest.fixture
def small_demo():
    t = 0.1 * np.arange(5)
    x = np.stack([np.diag([1.0 + k, 2.0]) for k in range(5)])
    return Demonstration(t=t, X=x)


@pytest.fixture
def fitted(small_demo):
    return MeanPolicy(scale=2.0, label="a").fit(small_demo)


# ------------------------------------------------------------------ parameters


def test_get_params_follow_the_init_signature():
    policy = MeanPolicy(scale=3.0, label="b")
    assert policy.get_params() == {"scale": 3.0, "label": "b"}
    assert repr(policy) == "MeanPolicy(scale=3.0, label='b')"


def test_is_fitted_and_not_fitted_error(small_demo):
    policy = MeanPolicy()
    assert not policy.is_fitted
    with pytest.raises(NotFittedError, match="fit"):
        policy.reproduce()
    assert policy.fit(small_demo) is policy
    assert policy.is_fitted


def test_saved_classes_are_found_through_the_registry():
    from methods import registry

    assert registry.policy_class("_test_mean") is MeanPolicy
    assert registry.policy_class("spd_dmp") is methods.SPDDMP
    assert registry.policy_class("gmr") is methods.RiemannianGMR


def test_an_unregistered_class_is_not_saved(tmp_path, small_demo):
    class Unregistered(MeanPolicy):
        method = ""

    class Inheriting(MeanPolicy):
        pass  # inherits the key "_test_mean", which loads as MeanPolicy

    for cls in (Unregistered, Inheriting):
        with pytest.raises(ValueError, match="register"):
            cls().fit(small_demo).save(tmp_path / "p.npz")
    assert not (tmp_path / "p.npz").exists()


def test_goal_switching_is_refused_by_default(fitted):
    assert MeanPolicy.supports_goal_switching is False
    with pytest.raises(GoalSwitchingNotSupported, match="supports_goal_switching"):
        fitted.set_goal(np.eye(2))
    with pytest.raises(GoalSwitchingNotSupported, match="goal_switch"):
        fitted.reproduce(goal_switch=(0.1, np.eye(2)))


# ------------------------------------------------------------------ as_demonstrations


def test_as_demonstrations_accepts_one_or_many(small_demo):
    assert as_demonstrations(small_demo) == [small_demo]
    assert as_demonstrations((small_demo, small_demo)) == [small_demo, small_demo]


def test_as_demonstrations_rejects_bad_input(small_demo):
    with pytest.raises(ValueError, match="at least one"):
        as_demonstrations([])
    with pytest.raises(ValueError, match="at least 6 samples"):
        as_demonstrations(small_demo, min_samples=6)
    other = Demonstration(t=[0.0, 1.0, 2.0], X=np.stack([np.eye(3)] * 3))
    with pytest.raises(ValueError, match="same size"):
        as_demonstrations([small_demo, other])
    with pytest.raises(ValueError, match="Demonstration"):
        as_demonstrations([np.eye(2)])


# ------------------------------------------------------------------ persistence


def test_save_load_round_trip(tmp_path, fitted):
    path = tmp_path / "policy.npz"
    fitted.save(path)
    for loaded in (MeanPolicy.load(path), methods.load(path), Policy.load(path)):
        assert type(loaded) is MeanPolicy
        assert loaded.get_params() == fitted.get_params()
        assert loaded.restored_
        assert loaded.count_ == 1 and isinstance(loaded.count_, int)
        np.testing.assert_array_equal(loaded.reproduce(), fitted.reproduce())


def test_saved_file_is_npz_with_json_metadata(tmp_path, fitted):
    path = tmp_path / "policy.npz"
    fitted.save(path)
    with np.load(path, allow_pickle=False) as data:
        meta = json.loads(str(data[METADATA_KEY][()]))
        assert set(data.files) == {METADATA_KEY, "mean_", "t_", "count_"}
    assert meta["format"] == FILE_FORMAT
    assert meta["method"] == "_test_mean"
    assert meta["params"] == {"scale": 2.0, "label": "a"}
    assert meta["version"] == methods.base.__version__


def test_save_requires_a_fit(tmp_path):
    with pytest.raises(NotFittedError):
        MeanPolicy().save(tmp_path / "p.npz")


def test_save_rejects_unserializable_params(tmp_path, small_demo):
    policy = MeanPolicy(label=object()).fit(small_demo)
    with pytest.raises(ValueError, match="JSON"):
        policy.save(tmp_path / "p.npz")


def test_corrupt_file(tmp_path):
    path = tmp_path / "corrupt.npz"
    path.write_bytes(b"this is not a numpy file" * 10)
    with pytest.raises(ValueError, match="not a (readable|valid) spd-dmp policy"):
        methods.load(path)
    path.write_bytes(b"PK\x03\x04" + b"\x00" * 60)
    with pytest.raises(ValueError, match="not a (readable|valid) spd-dmp policy"):
        methods.load(path)


def test_truncated_file(tmp_path, fitted):
    path = tmp_path / "policy.npz"
    fitted.save(path)
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 2])
    with pytest.raises(ValueError):
        methods.load(path)


def test_foreign_npz_without_metadata(tmp_path):
    path = tmp_path / "foreign.npz"
    np.savez(path, weights=np.ones(3))
    with pytest.raises(ValueError, match="no metadata"):
        methods.load(path)


def test_foreign_metadata_format(tmp_path):
    path = tmp_path / "foreign.npz"
    np.savez(path, **{METADATA_KEY: np.array(json.dumps({"format": "other"}))})
    with pytest.raises(ValueError, match="unknown format"):
        methods.load(path)
    np.savez(path, **{METADATA_KEY: np.array("not json {")})
    with pytest.raises(ValueError, match="not a readable"):
        methods.load(path)


def _write(path, meta, **arrays):
    np.savez(path, **{METADATA_KEY: np.array(json.dumps(meta))}, **arrays)


def _meta(**changes):
    meta = {
        "format": FILE_FORMAT,
        "method": "_test_mean",
        "version": "0",
        "params": {"scale": 1.0, "label": "x"},
        "attributes": ["mean_", "t_", "count_"],
    }
    meta.update(changes)
    return meta


GOOD = {"mean_": np.eye(2), "t_": np.arange(3.0), "count_": np.array(1)}


def test_unknown_method(tmp_path):
    path = tmp_path / "p.npz"
    _write(path, _meta(method="os.system"), **GOOD)
    with pytest.raises(ValueError, match="unknown method"):
        methods.load(path)


def test_missing_arrays(tmp_path):
    path = tmp_path / "p.npz"
    _write(path, _meta(), mean_=np.eye(2))
    with pytest.raises(ValueError, match="missing"):
        methods.load(path)
    # the class's attributes are required even when the metadata omits them
    _write(path, _meta(attributes=[]), mean_=np.eye(2))
    with pytest.raises(ValueError, match="missing"):
        methods.load(path)
    _write(path, _meta(attributes="mean_"), **GOOD)
    with pytest.raises(ValueError, match="attribute list"):
        methods.load(path)


def test_params_that_do_not_fit_the_class(tmp_path):
    path = tmp_path / "p.npz"
    _write(path, _meta(params={"scale": 1.0, "unknown": 3}), **GOOD)
    with pytest.raises(ValueError, match="do not fit"):
        methods.load(path)
    _write(path, _meta(params=[1, 2]), **GOOD)
    with pytest.raises(ValueError, match="incomplete"):
        methods.load(path)


def test_inconsistent_arrays_are_reported(tmp_path):
    path = tmp_path / "p.npz"
    _write(path, _meta(), **{**GOOD, "mean_": np.ones((2, 3))})
    with pytest.raises(ValueError, match="inconsistent"):
        methods.load(path)


def test_wrong_class(tmp_path, fitted):
    path = tmp_path / "p.npz"
    fitted.save(path)
    with pytest.raises(ValueError, match="not 'spd_dmp'"):
        methods.SPDDMP.load(path)


def test_pickled_objects_are_never_loaded(tmp_path):
    # an object array would need pickle, which would run code on load
    marker = tmp_path / "executed"

    class Payload:
        def __reduce__(self):
            return (open, (str(marker), "w"))

    path = tmp_path / "p.npz"
    arr = np.empty(1, dtype=object)
    arr[0] = Payload()
    np.savez(path, **{METADATA_KEY: np.array(json.dumps(_meta()))}, mean_=arr,
             t_=np.arange(3.0), count_=np.array(1))
    with pytest.raises(ValueError):
        methods.load(path)
    assert not marker.exists()


def test_zip_with_a_pickled_metadata_entry(tmp_path):
    path = tmp_path / "p.npz"
    arr = np.empty(1, dtype=object)
    arr[0] = {"format": FILE_FORMAT}
    np.save(tmp_path / f"{METADATA_KEY}.npy", arr, allow_pickle=True)
    with zipfile.ZipFile(path, "w") as zf:
        zf.write(tmp_path / f"{METADATA_KEY}.npy", f"{METADATA_KEY}.npy")
    with pytest.raises(ValueError):
        methods.load(path)


def test_a_plain_npy_file_is_a_clear_value_error(tmp_path):
    path = tmp_path / "weights.npy"
    np.save(path, np.eye(2))
    with pytest.raises(ValueError, match=r"single array \(.npy\)"):
        methods.load(path)
    with pytest.raises(ValueError, match=r"single array \(.npy\)"):
        MeanPolicy.load(path)


def test_files_of_a_later_format_version_are_refused(tmp_path, fitted):
    path = tmp_path / "p.npz"
    fitted.save(path)
    with np.load(path) as data:
        meta = json.loads(str(data[METADATA_KEY][()]))
    assert meta["format_version"] == FORMAT_VERSION
    _write(path, _meta(format_version=FORMAT_VERSION + 1, version="99.0"), **GOOD)
    with pytest.raises(ValueError, match="format version 2 .*upgrade spd-dmp"):
        methods.load(path)
    for bad in ("1", 0, True, 1.5):
        _write(path, _meta(format_version=bad), **GOOD)
        with pytest.raises(ValueError, match="format_version must be an integer"):
            methods.load(path)
    _write(path, _meta(version=3), **GOOD)
    with pytest.raises(ValueError, match="version field"):
        methods.load(path)
    # files written before the field existed have layout 1
    _write(path, _meta(), **GOOD)
    assert methods.load(path).restored_


def test_a_saved_dmp_of_a_later_format_version_is_refused(tmp_path):
    rng = np.random.default_rng(0)
    small_demo = Demonstration(t=0.1 * np.arange(20), X=expm(0.1 * np.cumsum(
        np.broadcast_to(np.diag([1.0, -1.0]), (20, 2, 2)) * rng.uniform(0.5, 1.0, (20, 1, 1)),
        axis=0)))
    path = tmp_path / "dmp.npz"
    methods.SPDDMP(n_basis=5).fit(small_demo).save(path)
    with np.load(path) as data:
        content = dict(data)
    meta = json.loads(str(content[METADATA_KEY][()]))
    meta["format_version"] = FORMAT_VERSION + 1
    content[METADATA_KEY] = np.array(json.dumps(meta))
    np.savez(path, **content)
    with pytest.raises(ValueError, match="format version 2"):
        methods.SPDDMP.load(path)


def test_load_of_a_class_without_a_key_checks_the_class(tmp_path, small_demo, fitted):
    class Keyless(MeanPolicy):
        method = ""

    methods.register("keyless", Keyless)
    path = tmp_path / "keyless.npz"
    Keyless().fit(small_demo).save(path)
    assert type(Keyless.load(path)) is Keyless and type(methods.load(path)) is Keyless
    other = tmp_path / "mean.npz"
    fitted.save(other)
    with pytest.raises(ValueError, match="not 'Keyless'"):
        Keyless.load(other)
