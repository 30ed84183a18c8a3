"""The command line of ``spd-eval generalize``: its options.

Kept apart from the runner so that ``spd-eval generalize --help`` imports none of
the experiment's code.
"""

from __future__ import annotations

from typing import Any

__all__ = ["add_arguments", "options"]


def add_arguments(group: Any) -> None:
    """Add ``--n-goals`` and ``--n-episodes`` (used by ``generalize`` only)."""
    group.add_argument("--n-goals", type=int, metavar="N",
                       help="new goals, and new starts, per seed (default: 100, with --quick: 10)")
    group.add_argument("--n-episodes", type=int, metavar="N",
                       help="draws per condition also run in the environment (default: 5, "
                       "with --quick: 1)")


def options(args: Any) -> dict[str, Any]:
    """Keyword options of :func:`~evaluation.experiments.generalize.runner.generalize` from
    the parsed command line.

    Raises
    ------
    ValueError
        On ``--n-goals`` < 1 or ``--n-episodes`` < 0.
    """
    n_goals = getattr(args, "n_goals", None)
    n_episodes = getattr(args, "n_episodes", None)
    if n_goals is not None and n_goals < 1:
        raise ValueError(f"--n-goals must be >= 1; found {n_goals}")
    if n_episodes is not None and n_episodes < 0:
        raise ValueError(f"--n-episodes must be >= 0; found {n_episodes}")
    quick = bool(getattr(args, "quick", False))
    return {
        "n_goals": n_goals if n_goals is not None else (10 if quick else 100),
        "n_episodes": n_episodes,
        "quick": quick,
    }
