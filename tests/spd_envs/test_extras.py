"""spd_envs._extras: install hints read from the installed metadata."""

import importlib.metadata

import pytest

from spd_envs import _extras


def test_hint_names_what_pypi_serves():
    declared = [r for r in importlib.metadata.requires("spd-dmp") if 'extra == "plot"' in r]
    assert _extras.extra_requirements("plot") == [r.split(";")[0].strip() for r in declared]
    assert _extras.install_hint("plot").startswith('python -m pip install "matplotlib')
    assert _extras.install_hint("plot").endswith('(extra "plot")')
    assert "spd-dmp[" not in _extras.install_hint("rl")


def test_unknown_extra_is_refused():
    with pytest.raises(ValueError, match=r"extra must be one of \[.*'plot'.*\]; found 'nope'"):
        _extras.install_hint("nope")


def test_without_metadata_the_clone_command(monkeypatch):
    def missing(name):
        raise importlib.metadata.PackageNotFoundError(name)

    monkeypatch.setattr(_extras.importlib.metadata, "requires", missing)
    hint = _extras.install_hint("plot")
    assert hint == 'python -m pip install ".[plot]" (from a clone of spd-dmp)'
