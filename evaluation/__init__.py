"""Experiments, error tables and timings; the ``spd-eval`` command.

The Python API, for notebooks and scripts:

- :func:`run_episode`: a policy run in the Gymnasium environment, as a tidy DataFrame;
- :func:`error_table`: per-time and summary errors between SPD profiles;
- :func:`time_call`: timing with warm-up, median and spread over repeats;
- :func:`reproduce`, :func:`goal_switch`, :func:`compare`: the paper's three
  experiments, and :func:`lasa`, :func:`rlasa`, each returning an
  :class:`ExperimentResult` of DataFrames (every experiment's function is
  ``evaluation.experiments.<name>.<name>``);
  :func:`run_experiment` runs any registered experiment by name,
  :func:`register_experiment` adds one;
- :class:`Settings`: the settings the experiments share, in one place.

The experiments live in :mod:`evaluation.experiments` (one folder each), the
harness they share in :mod:`evaluation.harness`, the output in
:mod:`evaluation.report`.
"""

import sys

from evaluation.episode import run_episode
from evaluation.metrics import error_table
from evaluation.registry import ExperimentResult, register_experiment, run_experiment
from evaluation.settings import Settings
from evaluation.timing import time_call
from spd_envs import __version__

# isort: off
from evaluation import experiments
from evaluation.experiments.lasa import lasa
from evaluation.experiments.paper import compare, goal_switch, reproduce
from evaluation.experiments.rlasa import rlasa
from evaluation.experiments.adapt import figures as _adapt_figures, runner as _adapt
from evaluation.experiments.generalize import figures as _generalize_figures
from evaluation.experiments.generalize import runner as _generalize
from evaluation.experiments.lasa import runner as _lasa
from evaluation.experiments.rlasa import dataset as _rlasa_dataset
from evaluation.experiments.rlasa import figures as _rlasa_figures
from evaluation.experiments.rlasa import protocols as _rlasa_protocols
from evaluation.experiments.rlasa import runner as _rlasa
# isort: on

# The modules of the experiments under their paths before the folders
# (``from evaluation.lasa_experiment import run_lasa``): the same module objects.
for _old, _module in (
    ("adapt", _adapt), ("plots_adapt", _adapt_figures),
    ("generalize", _generalize), ("plots_generalize", _generalize_figures),
    ("lasa_experiment", _lasa), ("rlasa_experiment", _rlasa),
    ("rlasa_protocols", _rlasa_protocols), ("plots_rlasa", _rlasa_figures),
    ("datasets.rlasa", _rlasa_dataset),
):
    sys.modules[f"{__name__}.{_old}"] = _module
del _old, _module

__all__ = [
    "ExperimentResult",
    "Settings",
    "__version__",
    "compare",
    "error_table",
    "experiments",
    "goal_switch",
    "lasa",
    "register_experiment",
    "reproduce",
    "rlasa",
    "run_experiment",
    "run_episode",
    "time_call",
]
