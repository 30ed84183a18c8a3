"""Tests of the method registry (methods.registry) and the experiment registry."""

import importlib.metadata
import sys

import numpy as np
import pytest
from standins import NoSwitchPolicy, ReplayPolicy

import methods
from evaluation import registry as experiments_registry
from evaluation.registry import ExperimentResult, register_experiment, run_experiment
from methods import registry
from spd_envs.mass_spring_damper.demos import rotating_stiffness


@pytest.fixture
def clean(isolated_registries, monkeypatch):
    """A private copy of the registry, with the entry points not loaded yet."""
    monkeypatch.setattr(registry, "_plugins_loaded", False)
    monkeypatch.setattr(registry.importlib.metadata, "entry_points", lambda group: [])


def test_builtins_are_registered_in_order():
    assert methods.available()[:2] == ["spd-dmp", "gmr"]
    assert type(methods.make("spd-dmp")) is methods.SPDDMP
    gmr = methods.make("gmr", n_states=4)
    assert type(gmr) is methods.RiemannianGMR and gmr.n_states == 4
    assert methods.make("gmr-4").get_params() == gmr.get_params()


def test_parse_spec_and_labels():
    assert methods.parse_spec("spd-dmp") == ("spd-dmp", {})
    assert methods.parse_spec("gmr") == ("gmr", {})
    assert methods.parse_spec("gmr-10") == ("gmr", {"n_states": 10})
    assert methods.label("spd-dmp") == "SPD-DMP"
    assert methods.label("gmr-4") == "GMM/GMR, 4 states"
    assert methods.label("gmr-1") == "GMM/GMR, 1 state"
    assert methods.label("gmr") == "GMM/GMR"


@pytest.mark.parametrize("spec", ["dmp", "gmr-", "gmr-x", "spd-dmp-3", "GMR-4", "", 4, None])
def test_unknown_specs_name_what_is_registered(spec):
    with pytest.raises(ValueError, match=r"method spec must be a registered name.*gmr-<n_states>"):
        methods.parse_spec(spec)


def test_spec_params_are_overridden_by_keywords():
    assert methods.make("gmr-4", n_states=7).n_states == 7
    assert methods.make("gmr-4", reg=1e-3).get_params()["reg"] == 1e-3
    with pytest.raises(ValueError, match="do not fit method 'gmr'"):
        methods.make("gmr-4", n_basis=3)


def test_register_a_class_and_a_factory(clean):
    methods.register("replay", ReplayPolicy, label="Replay")
    methods.register("scaled", lambda scale=2.0: NoSwitchPolicy(scale), spec_param="scale")
    assert methods.available()[-2:] == ["replay", "scaled"]
    assert methods.label("replay") == "Replay" and methods.label("scaled-3") == "scaled"
    assert methods.make("scaled-3").scale == 3
    demo = rotating_stiffness(n_samples=20)
    np.testing.assert_allclose(methods.make("scaled").fit(demo).reproduce(), 2.0 * demo.X)
    assert registry.accepts("replay", "scale") and not registry.accepts("replay", "seed")


@pytest.mark.parametrize("name, match", [
    ("Replay", "lower-case"), ("my method", "lower-case"), ("my-", "lower-case"),
    ("replay-2", "must not end in '-<digits>'"), ("spd-dmp", "already registered"),
])
def test_bad_names_are_refused(clean, name, match):
    with pytest.raises(ValueError, match=match):
        methods.register(name, ReplayPolicy)


def test_bad_factories_labels_and_spec_params(clean):
    with pytest.raises(ValueError, match="factory of 'x' must be"):
        methods.register("x", "ReplayPolicy")
    with pytest.raises(ValueError, match="label of 'x' must be"):
        methods.register("x", ReplayPolicy, label=3)
    with pytest.raises(ValueError, match="takes no 'n_states'"):
        methods.register("x", ReplayPolicy, spec_param="n_states")
    methods.register("x", lambda: "not a policy")
    with pytest.raises(TypeError, match="returned a str, not a methods.Policy"):
        methods.make("x")
    methods.register("spd-dmp", ReplayPolicy, overwrite=True)
    assert type(methods.make("spd-dmp")) is ReplayPolicy
    assert methods.available()[0] == "spd-dmp"  # overwriting keeps the place


def _entry_point(name, value):
    return importlib.metadata.EntryPoint(name=name, value=value, group=registry.ENTRY_POINT_GROUP)


def test_entry_points_are_loaded_once_on_first_use(clean, monkeypatch, tmp_path):
    (tmp_path / "third_party_methods.py").write_text(
        "from standins import ReplayPolicy as Replay\n"
    )
    (tmp_path / "third_party_module.py").write_text(
        "import methods\nfrom standins import NoSwitchPolicy\n"
        "methods.register('plugin-module', NoSwitchPolicy, label='Plugin')\n"
    )
    monkeypatch.syspath_prepend(str(tmp_path))
    for name in ("third_party_methods", "third_party_module"):
        monkeypatch.delitem(sys.modules, name, raising=False)
    calls = []

    def entry_points(group):
        calls.append(group)
        return [_entry_point("plugin-class", "third_party_methods:Replay"),
                _entry_point("plugin-module", "third_party_module")]

    monkeypatch.setattr(registry.importlib.metadata, "entry_points", entry_points)
    assert calls == [] and "third_party_module" not in sys.modules  # nothing at import
    assert methods.available()[-2:] == ["plugin-class", "plugin-module"]
    assert type(methods.make("plugin-class")) is ReplayPolicy
    assert methods.label("plugin-module") == "Plugin"
    methods.available()
    assert calls == [registry.ENTRY_POINT_GROUP]


def test_a_broken_entry_point_warns_and_the_others_load(clean, monkeypatch):
    monkeypatch.setattr(registry.importlib.metadata, "entry_points", lambda group: [
        _entry_point("broken", "no_such_module_anywhere:Policy"),
        _entry_point("silent", "json"),  # a module that registers nothing
    ])
    with pytest.warns(registry.PluginWarning) as caught:
        names = methods.available()
    assert "broken" not in names and "spd-dmp" in names
    messages = [str(w.message) for w in caught]
    assert any("'broken'" in m and "ModuleNotFoundError" in m for m in messages)
    assert any("'silent'" in m and "registered no 'silent'" in m for m in messages)


def test_load_finds_classes_through_the_registry(tmp_path, clean):
    demo = rotating_stiffness(n_samples=60)
    path = tmp_path / "gmr.npz"
    methods.make("gmr-2").fit(demo).save(path)
    assert type(methods.load(path)) is methods.RiemannianGMR
    registry.unregister("gmr")
    with pytest.raises(ValueError, match="unknown method 'riemannian_gmr'"):
        methods.load(path)


# --------------------------------------------------------------------------- experiments


def test_builtin_experiments_are_registered():
    known = experiments_registry.experiments()
    assert list(known)[:4] == ["reproduce", "goal-switch", "compare", "lasa"]
    assert [n for n, e in known.items() if e.in_all] == ["reproduce", "goal-switch", "compare"]
    assert known["lasa"].add_arguments is not None and known["lasa"].options is not None


def test_register_and_run_an_experiment(isolated_registries):
    seen = {}

    def study(settings=None, *, seeds=(0,), **options):
        seen.update(options, seeds=seeds)
        return ExperimentResult("study")

    register_experiment("study", study, help="a study")
    assert run_experiment("study", None, seeds=[3], size=2).name == "study"
    assert seen == {"seeds": [3], "size": 2}
    for name in ("all", "", "-x"):
        with pytest.raises(ValueError, match="other than 'all'"):
            register_experiment(name, study, help="x")
    with pytest.raises(ValueError, match="already registered"):
        register_experiment("study", lambda *a, **k: None, help="x")
    with pytest.raises(ValueError, match="options of experiment 'y' must be callable"):
        register_experiment("y", study, help="x", options="no")
    with pytest.raises(ValueError, match="experiment must be one of"):
        run_experiment("nope")
