"""Methods that learn SPD-valued skills, behind one :class:`Policy` interface.

Every method is registered in :mod:`methods.registry` under a name
(:func:`available` lists them) and built with :func:`make`; the built-in ones
are registered here, others by their own module or through the entry-point
group ``spd_dmp.methods``.
"""

from methods._dmp_numerics import StepSizeWarning
from methods.base import (
    GoalSwitchingNotSupported,
    NotFittedError,
    Policy,
    as_demonstrations,
    load,
)
from methods.dmp import SPDDMP
from methods.gmr import RiemannianGMR
from methods.registry import available, label, make, parse_spec, register


def _gmr_label(params: dict) -> str:
    states = params.get("n_states")
    return "GMM/GMR" if states is None else f"GMM/GMR, {states} state{'s' * (states != 1)}"


register("spd-dmp", SPDDMP, label="SPD-DMP")
register("gmr", RiemannianGMR, label=_gmr_label, spec_param="n_states")

# The baselines and SDS-RM register themselves at import, after the built-ins.
from methods.cholesky_dmp import CholeskyDMP  # noqa: E402
from methods.euclidean_dmp import EuclideanDMP  # noqa: E402
from methods.log_euclidean_dmp import LogEuclideanDMP  # noqa: E402
from methods.sds_rm import SDSRM  # noqa: E402
from methods.similarity_blend import SimilarityBlend  # noqa: E402
from methods.start_conditioned import StartConditionedMean  # noqa: E402
from methods.transfer_blend import TransferBlend  # noqa: E402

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
