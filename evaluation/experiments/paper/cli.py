"""The command line of the paper's experiments: the default methods of ``compare``.

Kept apart from the runner so that ``spd-eval compare --help`` imports none of the
experiment's code.
"""

from __future__ import annotations

from evaluation.settings import DMP_METHODS, Settings

__all__ = ["method_names"]


def method_names(settings: Settings) -> list[str]:
    """The default methods of :func:`~evaluation.experiments.paper.runner.compare`:
    ``gmr-<states>`` for each number of states of ``settings.gmr_states``, then the
    DMPs of :data:`~evaluation.settings.DMP_METHODS`."""
    return [f"gmr-{k}" for k in settings.gmr_states] + list(DMP_METHODS)
