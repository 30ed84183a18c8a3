"""Dynamic movement primitives of SPD matrices: SPD-DMP and its coordinate baselines.

- :mod:`~methods.dmp.spd_dmp`: :class:`SPDDMP`, the geometry-aware DMP
  (``spd-dmp``);
- :mod:`~methods.dmp.coordinate`: :class:`~methods.dmp.coordinate.CoordinateDMP`,
  the base of the DMPs run on coordinates ``y = phi(X)``, and its three
  baselines :mod:`~methods.dmp.euclidean` (``euclidean-dmp``),
  :mod:`~methods.dmp.cholesky` (``cholesky-dmp``) and
  :mod:`~methods.dmp.log_euclidean` (``log-euclidean-dmp``);
- :mod:`~methods.dmp.numerics`: phase, basis functions, ridge regression and
  the rollouts every DMP here shares (internal);
- :mod:`~methods.dmp.checks`: the validation of the gains, goals and goal
  switches every DMP here shares (internal);
- :mod:`~methods.dmp.policy_search`: not a :class:`~methods.Policy` but a way
  of improving one: reward-driven search (PI^BB, CMA-ES) over the forcing
  weights of a fitted SPD-DMP.

Each method module registers its method in :mod:`methods.registry` at import.
"""

from methods.dmp.numerics import StepSizeWarning
from methods.dmp.spd_dmp import SPDDMP

__all__ = ["SPDDMP", "StepSizeWarning"]
