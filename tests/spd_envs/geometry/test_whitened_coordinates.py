"""Tests of the whitened tangent coordinates: references by scipy, the kernels, errors."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg

from spd_envs import manifold as mf
from spd_envs.geometry import kernels


def _reference(base, point):
    """vec(logm(B^-1/2 P B^-1/2)) by scipy's fractional power and logm."""
    inv_root = np.real(scipy.linalg.fractional_matrix_power(base, -0.5))
    log = np.real(scipy.linalg.logm(inv_root @ point @ inv_root))
    return mf.vec(0.5 * (log + log.T))


@pytest.mark.parametrize("m", [2, 3, 5])
def test_whitened_log_matches_scipy_and_the_affine_invariant_geometry(m):
    base = mf.random_spd(m, rng=1, cond=50.0)
    point = mf.random_spd(m, rng=2, cond=50.0, scale=3.0)
    y = mf.whitened_log(base, point)
    np.testing.assert_allclose(y, _reference(base, point), atol=1e-10)
    # orthonormal coordinates of the affine-invariant metric at the base
    np.testing.assert_allclose(np.linalg.norm(y), mf.affine_invariant(base, point), rtol=1e-12)
    # congruence_matrix(B^1/2) takes them to the plain Mandel coordinates of Log_B(P)
    plain = mf.congruence_matrix(mf.sqrtm(base)) @ y
    np.testing.assert_allclose(plain, mf.vec(mf.log_map(base, point)), atol=1e-10)
    np.testing.assert_allclose(mf.whitened_exp(base, y), point, rtol=1e-10)


@pytest.mark.parametrize("m", [2, 3])
def test_kernels_are_the_public_functions_without_checks(m):
    base = mf.random_spd(m, (4,), rng=3, cond=20.0)
    point = mf.random_spd(m, (4,), rng=4, cond=20.0)
    root, inv_root = kernels.sqrt_invsqrt(base, "base")
    y = kernels.whitened_log(inv_root, point)
    np.testing.assert_allclose(y, mf.whitened_log(base, point), atol=1e-12)
    np.testing.assert_allclose(kernels.whitened_exp(root, y), mf.whitened_exp(base, y), rtol=1e-12)


def test_whitened_log_is_range_safe():
    base, point = 1e-300 * np.eye(2), 1e300 * np.eye(2)
    expected = [600 * np.log(10.0)] * 2 + [0.0]
    np.testing.assert_allclose(mf.whitened_log(base, point), expected, atol=1e-9)


@pytest.mark.parametrize("call, message", [
    (lambda: mf.whitened_log(np.eye(2), -np.eye(2)), "point must be symmetric positive definite"),
    (lambda: mf.whitened_log(np.eye(2), np.eye(3)), "base and point must hold matrices"),
    (lambda: mf.whitened_exp(np.eye(2), np.zeros(6)), r"coords must have shape \(\.\.\., 3\)"),
    (lambda: mf.whitened_exp(np.eye(2), [np.nan, 0, 0]), "coords must be finite"),
    (lambda: mf.whitened_exp(np.eye(2), [1j, 0, 0]), "coords must be an array of real numbers"),
    (lambda: mf.whitened_exp(np.eye(2), [800.0, 0, 0]), "whitened_exp overflows"),
    (lambda: mf.whitened_exp(np.stack([np.eye(2)] * 2), np.zeros((3, 3))),
     "base and coords must have broadcastable batch shapes"),
])
def test_whitened_coordinates_refuse_bad_input(call, message):
    with pytest.raises(ValueError, match=message):
        call()


def test_geometry_refuses_booleans_as_every_array_check_does():
    with pytest.raises(ValueError, match="x must be an array of real numbers; found booleans"):
        mf.sqrtm(np.eye(2, dtype=bool))
