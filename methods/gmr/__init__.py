"""GMM/GMR on the SPD manifold: a Riemannian Gaussian mixture over (time, SPD matrix)
and its regression.

- :mod:`~methods.gmr.policy`: :class:`RiemannianGMR`, the method (``gmr``);
- :mod:`~methods.gmr.riemannian_gmm`: EM in whitened tangent coordinates and
  the regression (internal).
"""

from methods.gmr.policy import GMRRegularizationWarning, RiemannianGMR

__all__ = ["GMRRegularizationWarning", "RiemannianGMR"]
