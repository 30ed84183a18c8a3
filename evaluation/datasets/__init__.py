"""Datasets of real demonstrations turned into SPD-valued skills.

:mod:`evaluation.datasets.lasa` builds manipulability and variability-stiffness
profiles from the LASA handwriting dataset (optional extra ``lasa``); the R-LASA
SPD benchmark built from the same data lives with its experiment
(:mod:`evaluation.experiments.rlasa.dataset`, also importable as
``evaluation.datasets.rlasa``); :mod:`evaluation.datasets.panda_lasa` the
Panda-LASA benchmark, the 3x3 manipulability of the package's Panda drawing the same
shapes (extras ``lasa`` and ``robot``). Importing this package never imports an
optional dependency; the data is read on first use.
"""

__all__ = ["lasa", "panda_lasa"]
