"""Methods that blend the demonstrations of several starts, and their timing tools.

- :mod:`~methods.blends.start_conditioned`: :class:`StartConditionedMean`
  (``start-conditioned``);
- :mod:`~methods.blends.similarity`: :class:`SimilarityBlend` (``similarity-blend``);
- :mod:`~methods.blends.transfer`: :class:`TransferBlend` (``transfer-blend``);
- :mod:`~methods.blends.alignment`: pairing, distances and re-timing of
  trajectories that differ in timing (not a method: the tools the transfer
  blend and the R-LASA protocols use).
"""

from methods.blends.similarity import SimilarityBlend
from methods.blends.start_conditioned import StartConditionedMean
from methods.blends.transfer import TransferBlend

__all__ = ["SimilarityBlend", "StartConditionedMean", "TransferBlend"]
