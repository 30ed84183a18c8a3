"""Experiments, error tables and timings; the ``spd-eval`` command.

The Python API, for notebooks and scripts:

- :func:`run_episode`: a policy run in the Gymnasium environment, as a tidy DataFrame;
- :func:`error_table`: per-time and summary errors between SPD profiles;
- :func:`time_call`: timing with warm-up, median and spread over repeats;
- :func:`reproduce`, :func:`goal_switch`, :func:`compare`: the paper's three
  experiments, and :func:`lasa`, each returning an :class:`ExperimentResult`
  of DataFrames; :func:`run_experiment` runs any registered experiment by
  name, :func:`register_experiment` adds one;
- :class:`Settings`: every setting of the experiments, in one place.
"""

from evaluation.episode import run_episode
from evaluation.experiments import compare, goal_switch, reproduce
from evaluation.lasa_experiment import lasa
from evaluation.metrics import error_table
from evaluation.registry import ExperimentResult, register_experiment, run_experiment
from evaluation.settings import Settings
from evaluation.timing import time_call
from spd_envs import __version__

__all__ = [
    "ExperimentResult",
    "Settings",
    "__version__",
    "compare",
    "error_table",
    "goal_switch",
    "lasa",
    "register_experiment",
    "reproduce",
    "run_experiment",
    "run_episode",
    "time_call",
]
