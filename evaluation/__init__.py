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

Importing the package is cheap: each name above is imported when first used
(``spd-eval --help`` needs none of numpy, pandas, scipy or the methods).
"""

from evaluation._lazy import alias_modules, lazy_attributes

_EXPERIMENTS = "evaluation.experiments"

__getattr__, __dir__ = lazy_attributes(__name__, {
    "ExperimentResult": "evaluation.registry:ExperimentResult",
    "Settings": "evaluation.settings:Settings",
    "__version__": "spd_envs:__version__",
    "compare": f"{_EXPERIMENTS}.paper.runner:compare",
    "error_table": "evaluation.metrics:error_table",
    "experiments": _EXPERIMENTS,
    "goal_switch": f"{_EXPERIMENTS}.paper.runner:goal_switch",
    "lasa": f"{_EXPERIMENTS}.lasa.runner:lasa",
    "register_experiment": "evaluation.registry:register_experiment",
    "reproduce": f"{_EXPERIMENTS}.paper.runner:reproduce",
    "rlasa": f"{_EXPERIMENTS}.rlasa.runner:rlasa",
    "run_experiment": "evaluation.registry:run_experiment",
    "run_episode": "evaluation.episode:run_episode",
    "time_call": "evaluation.timing:time_call",
})

# The modules of the experiments under their paths before the folders
# (``from evaluation.lasa_experiment import run_lasa``): the same module objects.
alias_modules({
    f"{__name__}.{old}": f"{_EXPERIMENTS}.{new}" for old, new in (
        ("adapt", "adapt.runner"), ("plots_adapt", "adapt.figures"),
        ("generalize", "generalize.runner"), ("plots_generalize", "generalize.figures"),
        ("lasa_experiment", "lasa.runner"), ("rlasa_experiment", "rlasa.runner"),
        ("rlasa_protocols", "rlasa.protocols"), ("plots_rlasa", "rlasa.figures"),
        ("datasets.rlasa", "rlasa.dataset"),
    )
})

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
