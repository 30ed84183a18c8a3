"""Datasets of real demonstrations turned into SPD-valued skills.

:mod:`evaluation.datasets.lasa` builds manipulability and variability-stiffness
profiles from the LASA handwriting dataset (optional extra ``lasa``);
:mod:`evaluation.datasets.rlasa` the R-LASA SPD benchmark from the same data. Importing
this package never imports an optional dependency; the data is read on first use.
"""

__all__ = ["lasa", "rlasa"]
