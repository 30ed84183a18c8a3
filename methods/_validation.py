"""Checks of scalar hyper-parameters shared by the methods (from :mod:`spd_envs._validation`)."""

from __future__ import annotations

from spd_envs._validation import finite_float, one_of, positive_float, positive_int, real_array

__all__ = ["finite_float", "one_of", "positive_float", "positive_int", "real_array"]
