"""Test configuration and the fixtures shared by every test module.

- ``isolated_registries``: the method and experiment registries restored after
  the test, so a test may register, overwrite or unregister freely;
- ``standins``: the closed-form stand-ins of standins.py registered as
  ``spd-dmp`` and ``gmr`` (in isolated registries);
- ``demo``: the paper's demonstration, :func:`rotating_stiffness` with its
  defaults (400 samples of 2x2 recorded in the environment), built once (a
  module needing another demonstration defines its own fixture under another
  name).

Markers (registered in pyproject.toml): ``integration`` for end-to-end runs of
``spd-eval`` and of whole experiments, ``docs`` for the tests that execute or
check a page of docs/ or the README; ``python -m pytest -m "not integration"``
is the fast loop.
"""

import pytest
from hypothesis import settings
from standins import NoSwitchPolicy, ReplayPolicy

from evaluation import registry as experiment_registry
from methods import registry
from spd_envs.demos import rotating_stiffness

# Derandomized examples and no deadline: the suite gives the same result on
# every run and every machine, so CI never flakes.
settings.register_profile("deterministic", derandomize=True, deadline=None, max_examples=30)
settings.load_profile("deterministic")


@pytest.fixture
def isolated_registries(monkeypatch):
    """Copies of the method and experiment registries, the originals restored afterwards."""
    monkeypatch.setattr(registry, "_ENTRIES", dict(registry._ENTRIES))
    monkeypatch.setattr(registry, "_plugins_loaded", registry._plugins_loaded)
    monkeypatch.setattr(experiment_registry, "_EXPERIMENTS",
                        dict(experiment_registry._EXPERIMENTS))
    monkeypatch.setattr(experiment_registry, "_plugins_loaded",
                        experiment_registry._plugins_loaded)


def _gmr_standin(n_states=10, **ignored):
    return NoSwitchPolicy(scale=1.0 + 1.0 / n_states)


@pytest.fixture
def standins(isolated_registries):
    """Register the closed-form stand-ins of standins.py as ``spd-dmp`` and ``gmr``.

    The registry is restored afterwards, so other tests see the real methods.
    """
    registry.register("spd-dmp", ReplayPolicy, label="SPD-DMP", overwrite=True)
    registry.register("gmr", _gmr_standin, label=registry.entry("gmr").label,
                      spec_param="n_states", overwrite=True)


@pytest.fixture(scope="session")
def demo():
    """The paper's demonstration (``rotating_stiffness()``), shared: do not modify it."""
    return rotating_stiffness()
