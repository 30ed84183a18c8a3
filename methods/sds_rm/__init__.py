"""SDS-RM: stable dynamical systems on Riemannian manifolds (Saveriano et al.).

- :mod:`~methods.sds_rm.policy`: :class:`SDSRM`, the method (``sds-rm``);
- :mod:`~methods.sds_rm.numerics`: the joint GMM of the diffeomorphism, its
  regression, Jacobian and inverse (internal).
"""

from methods.sds_rm.policy import SDSRM

__all__ = ["SDSRM"]
