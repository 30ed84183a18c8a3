"""Methods that learn SPD-valued skills, behind one :class:`Policy` interface.

The infrastructure is :mod:`methods.base` (the :class:`Policy` interface, saving
and loading) and :mod:`methods.registry` (names, labels, factories); the methods
come in families, each a subpackage: :mod:`methods.dmp` (SPD-DMP and the
coordinate DMPs), :mod:`methods.gmr`, :mod:`methods.sds_rm` and
:mod:`methods.blends`. Every method module registers its method at import
(``register(name, factory, ...)`` at its end); this package imports each one,
in the order :func:`available` lists them. Other packages add methods through
the entry-point group ``spd_dmp.methods``.
"""

import sys

from methods.base import (
    GoalSwitchingNotSupported,
    NotFittedError,
    Policy,
    as_demonstrations,
    load,
)
from methods.registry import available, label, make, parse_spec, register

# The built-in methods, imported (so registered) in the order available() lists them.
# isort: off
from methods.dmp.spd_dmp import SPDDMP
from methods.gmr.policy import RiemannianGMR
from methods.dmp.cholesky import CholeskyDMP
from methods.dmp.euclidean import EuclideanDMP
from methods.dmp.log_euclidean import LogEuclideanDMP
from methods.sds_rm.policy import SDSRM
from methods.blends.start_conditioned import StartConditionedMean
from methods.blends.similarity import SimilarityBlend
from methods.blends.transfer import TransferBlend
from methods.dmp import cholesky, euclidean, log_euclidean, policy_search
from methods.dmp.numerics import StepSizeWarning
from methods.blends import alignment, similarity, start_conditioned, transfer
# isort: on

# The modules of the methods under their paths before the families
# (``from methods.transfer_blend import transfer``): the same module objects.
for _old, _module in (
    ("cholesky_dmp", cholesky), ("euclidean_dmp", euclidean),
    ("log_euclidean_dmp", log_euclidean), ("policy_search", policy_search),
    ("start_conditioned", start_conditioned), ("similarity_blend", similarity),
    ("transfer_blend", transfer), ("alignment", alignment),
):
    sys.modules[f"{__name__}.{_old}"] = _module
del _old, _module

__all__ = [
    "CholeskyDMP",
    "EuclideanDMP",
    "GoalSwitchingNotSupported",
    "LogEuclideanDMP",
    "NotFittedError",
    "Policy",
    "RiemannianGMR",
    "SDSRM",
    "SPDDMP",
    "SimilarityBlend",
    "StartConditionedMean",
    "StepSizeWarning",
    "TransferBlend",
    "as_demonstrations",
    "available",
    "label",
    "load",
    "make",
    "parse_spec",
    "register",
]
