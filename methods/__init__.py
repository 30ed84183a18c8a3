"""Methods that learn SPD-valued skills, behind one :class:`Policy` interface."""

from methods._dmp_numerics import StepSizeWarning
from methods.base import (
    GoalSwitchingNotSupported,
    NotFittedError,
    Policy,
    as_demonstrations,
    load,
)
from methods.cholesky_dmp import CholeskyDMP
from methods.dmp import SPDDMP
from methods.euclidean_dmp import EuclideanDMP
from methods.gmr import RiemannianGMR
from methods.log_euclidean_dmp import LogEuclideanDMP

__all__ = [
    "CholeskyDMP",
    "EuclideanDMP",
    "GoalSwitchingNotSupported",
    "LogEuclideanDMP",
    "NotFittedError",
    "Policy",
    "RiemannianGMR",
    "SPDDMP",
    "StepSizeWarning",
    "as_demonstrations",
    "load",
]
