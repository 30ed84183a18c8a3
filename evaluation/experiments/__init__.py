"""The built-in experiments, one folder each; importing this package registers them.

============================  =====================================================
``paper/``                    ``reproduce``, ``goal-switch``, ``compare``: the
                              paper's three experiments and Figs. 1-5
``lasa/``                     LASA handwriting skills as SPD profiles
``adapt/``                    policy search adapts the imitated SPD-DMP
``generalize/``               new goals, new starts, mid-movement switches
``rlasa/``                    the R-LASA SPD benchmark, its protocols and dataset
``manipulability/``           the Panda-LASA benchmark learned, and tracked by the arm
============================  =====================================================

Each folder holds its runner (``runner.py``), its figures (``figures.py``) and its
settings, and registers its experiment in its ``__init__.py``
(:func:`evaluation.registry.register_experiment`); the imports below are the one
list of built-in experiments, in the order ``spd-eval --help`` shows them. The
harness they share is :mod:`evaluation.harness`; its functions are importable from
here too, as before the folders (``from evaluation.experiments import demonstration``).

The folders register their experiments by reference (``"module:name"``): importing
this package imports no runner, no figure and no method; each is imported when its
experiment runs.
"""

from evaluation._lazy import lazy_attributes

# isort: off
from evaluation.experiments import paper, lasa, adapt, generalize, rlasa, contact  # noqa: F401
from evaluation.experiments import manipulability  # noqa: F401
# isort: on

__getattr__, __dir__ = lazy_attributes(__name__, {
    **{name: f"evaluation.experiments.paper.runner:{name}"
       for name in ("compare", "goal_switch", "method_names", "reproduce", "rotate_goal")},
    **{name: f"evaluation.harness:{name}"
       for name in ("check_methods", "demonstration", "demonstration_kwargs",
                    "demonstration_seed", "make_policy", "policy_params",
                    "recording_environment", "run_methods", "table_one")},
})

__all__ = [
    "check_methods",
    "compare",
    "demonstration",
    "demonstration_kwargs",
    "demonstration_seed",
    "goal_switch",
    "make_policy",
    "method_names",
    "policy_params",
    "recording_environment",
    "reproduce",
    "rotate_goal",
    "run_methods",
    "table_one",
]
