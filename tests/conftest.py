"""Test configuration shared by every test module."""

import os

import pytest
from hypothesis import settings
from standins import NoSwitchPolicy, ReplayPolicy

from methods import registry

# Derandomized examples and no deadline: the suite gives the same result on
# every run and every machine, so CI never flakes.
settings.register_profile("deterministic", derandomize=True, deadline=None, max_examples=30)
settings.load_profile("deterministic")


def _gmr_standin(n_states=10, **ignored):
    return NoSwitchPolicy(scale=1.0 + 1.0 / n_states)


@pytest.fixture
def standins(monkeypatch):
    """Register the closed-form stand-ins of standins.py as ``spd-dmp`` and ``gmr``.

    The registry is restored afterwards, so other tests see the real methods.
    """
    monkeypatch.setattr(registry, "_ENTRIES", dict(registry._ENTRIES))
    registry.register("spd-dmp", ReplayPolicy, label="SPD-DMP", overwrite=True)
    registry.register("gmr", _gmr_standin, label=registry.entry("gmr").label,
                      spec_param="n_states", overwrite=True)


def pytest_addoption(parser):
    parser.addoption("--integration", action="store_true",
                     help="run the tests marked integration (CI runs them: CI is set there)")


def pytest_collection_modifyitems(config, items):
    in_ci = os.environ.get("CI", "").lower() in ("1", "true", "yes")
    if config.getoption("--integration") or in_ci:
        return
    skip = pytest.mark.skip(reason="integration: long; run with --integration (CI runs it)")
    for item in items:
        if "integration" in item.keywords:
            item.add_marker(skip)
