"""Tests of spd_envs.geometry.spd2, the 2x2 kernels: exact references and agreement with numpy."""

from __future__ import annotations

import math
from decimal import Decimal, localcontext
from fractions import Fraction

import numpy as np
import pytest
import scipy.linalg
from hypothesis import given
from hypothesis import strategies as st

from spd_envs import manifold as mf
from spd_envs.geometry import (
    spd2 as _spd2,  # hypothesis derandomizes by source: the old name keeps the examples
)

seeds = st.integers(0, 2**31 - 1)
EPS = Fraction(float(np.finfo(float).eps))
conds = st.sampled_from([1.0, 1e2, 1e6, 1e10, 1e14])
scales = st.sampled_from([1e-300, 1e-100, 1.0, 1e100, 1e280])


def exact_det(x):
    a, b, d = (Fraction(float(v)) for v in (x[0, 0], x[0, 1], x[1, 1]))
    return a * d - b * b


@given(seeds, conds, scales)
def test_det_is_accurate_to_a_few_ulps_of_the_exact_determinant(seed, cond, scale):
    x = mf.random_spd(2, rng=seed, cond=cond) * scale
    x[1, 0] = x[0, 1]
    mant, exp = _spd2.det(x)
    exact = exact_det(x)
    got = Fraction(float(mant)) * Fraction(2) ** int(exp)
    assert abs(got - exact) <= 8 * EPS * abs(exact)


@given(seeds, conds, scales)
def test_small_eigenvalue_is_accurate_where_mean_minus_r_cancels(seed, cond, scale):
    x = mf.random_spd(2, rng=seed, cond=cond) * scale
    x[1, 0] = x[0, 1]
    lo, hi = _spd2.eigvalsh(x)
    assert 0 < lo <= hi
    # lo * hi is the determinant of the matrix as stored, to a few ulps
    product = Fraction(float(lo)) * Fraction(float(hi))
    exact = exact_det(x)
    assert abs(product - exact) <= 16 * EPS * exact
    np.testing.assert_allclose(hi, np.linalg.eigvalsh(x / scale)[-1] * scale, rtol=1e-13)


@given(seeds, st.sampled_from([10.0, 1e3, 1e8]))
def test_projectors_rebuild_the_matrix_and_match_eigh(seed, cond):
    x = mf.random_spd(2, 5, rng=seed, cond=cond)
    lo, hi, c2, s2, cs = _spd2.eig(x)
    atol = 8 * np.finfo(float).eps * np.abs(x).max()
    np.testing.assert_allclose(_spd2.assemble(lo, hi, c2, s2, cs), x, rtol=0, atol=atol)
    w, v = np.linalg.eigh(x)
    np.testing.assert_allclose(np.stack([lo, hi], -1), w, rtol=1e-10 * cond)
    np.testing.assert_allclose(c2, v[:, 0, 1] ** 2, atol=1e-12)
    np.testing.assert_allclose(c2 + s2, 1.0, rtol=1e-15)


def test_eig_of_multiples_of_the_identity_and_of_indefinite_matrices():
    lo, hi, c2, s2, cs = _spd2.eig(np.array([[3.0, 0.0], [0.0, 3.0]]))
    assert (lo, hi, c2, s2, cs) == (3.0, 3.0, 1.0, 0.0, 0.0)
    x = np.array([[-5.0, 2.0], [2.0, 1.0]])
    np.testing.assert_allclose(_spd2.eigvalsh(x), np.linalg.eigvalsh(x), rtol=1e-15)


def test_whitened_determinant_keeps_the_small_eigenvalue_positive():
    # a pair whose whitened product has cond ~ 1e20: its rounded entries are indefinite
    rng = np.random.default_rng(5)
    a = mf.random_spd(2, rng=rng, cond=1e10)
    b = mf.random_spd(2, rng=rng, cond=1e10)
    inv_root = mf.invsqrtm(a)
    whitened = _spd2.congruence(inv_root, b)
    det = _spd2.det_ratio(_spd2.det(b), _spd2.det(a))
    lo, hi = _spd2.eigvalsh(whitened, det)
    assert lo > 0
    exact = exact_det(b) / exact_det(a)
    assert abs(Fraction(float(lo)) * Fraction(float(hi)) / exact - 1) < 1e-12


@given(seeds, conds)
def test_polar_rotation_is_orthogonal_and_leaves_an_spd_factor(seed, cond):
    rng = np.random.default_rng(seed)
    f = mf.sqrtm(mf.random_spd(2, rng=rng, cond=cond)) @ mf.invsqrtm(
        mf.random_spd(2, rng=rng, cond=cond)
    )
    u = _spd2.polar_rotation(f)
    np.testing.assert_allclose(u @ u.T, np.eye(2), atol=1e-15)
    reference, _ = scipy.linalg.polar(f)
    np.testing.assert_allclose(u, reference, atol=1e-6)


@given(seeds, st.sampled_from([1e-3, 0.5, 5.0, 100.0]))
def test_scalar_kernels_match_numpy(seed, size):
    rng = np.random.default_rng(seed)
    g = rng.standard_normal((2, 2)) * size
    w = 0.5 * (g + g.T)
    e11, e12, e22 = _spd2.expm_scalar(w[0, 0], w[0, 1], w[1, 1])
    lam, vec = np.linalg.eigh(w)
    reference = (vec * np.exp(lam)) @ vec.T
    atol = 1e-13 * np.abs(reference).max()
    np.testing.assert_allclose([[e11, e12], [e12, e22]], reference, rtol=1e-12, atol=atol)
    x = mf.random_spd(2, rng=rng, cond=1e4)
    lo, hi, c, s = _spd2.eigh_scalar(x[0, 0], x[0, 1], x[1, 1])
    np.testing.assert_allclose([lo, hi], _spd2.eigvalsh(x), rtol=1e3 * np.finfo(float).eps)
    l11, l12, l22 = _spd2.function_scalar(math.log(lo), math.log(hi), c, s)
    np.testing.assert_allclose([[l11, l12], [l12, l22]], mf.logm(x), atol=1e-13)
    p = mf.sqrtm(mf.random_spd(2, rng=rng))
    k11, k12, k22 = _spd2.congruence_scalar(p[0, 0], p[0, 1], p[1, 1], e11, e12, e22)
    np.testing.assert_allclose([[k11, k12], [k12, k22]], p @ [[e11, e12], [e12, e22]] @ p)


def test_expm_scalar_overflows_loudly():
    with pytest.raises(OverflowError):
        _spd2.expm_scalar(800.0, 0.0, 800.0)


def test_pauli_coordinates_round_trip():
    x = mf.random_spd(2, (3, 4), rng=1)
    np.testing.assert_allclose(_spd2.from_pauli(_spd2.pauli(x)), x, rtol=1e-15)
    v = mf.vec(x)
    np.testing.assert_allclose(v @ _spd2.MANDEL_TO_PAULI.T, _spd2.pauli(x), rtol=1e-15)


def test_an_empty_batch_gives_empty_results():
    empty = np.empty((0, 2, 2))
    assert mf.is_spd(empty).shape == (0,)
    assert mf.logm(empty).shape == (0, 2, 2)


def exact_log_congruent(a, x):
    """``vec logm(a x a^T)`` from the exact congruent entries, eigenvalues to 60 digits."""
    a = [[Fraction(float(v)) for v in row] for row in a]
    x = [[Fraction(float(v)) for v in row] for row in x]
    ax = [[sum(a[i][k] * x[k][j] for k in range(2)) for j in range(2)] for i in range(2)]
    with localcontext() as context:
        context.prec = 60
        w00, w01, w11 = (Decimal(f.numerator) / Decimal(f.denominator) for f in (
            sum(ax[0][k] * a[0][k] for k in range(2)), sum(ax[0][k] * a[1][k] for k in range(2)),
            sum(ax[1][k] * a[1][k] for k in range(2))))
        r = (((w00 - w11) / 2) ** 2 + w01 * w01).sqrt()
        hi, lo = (w00 + w11) / 2 + r, (w00 + w11) / 2 - r
        # log(hi) P_hi + log(lo) P_lo with P_hi = (W - lo I) / 2r
        slope = (hi.ln() - lo.ln()) / (2 * r)
        return [float(lo.ln() + slope * (w00 - lo)), float(lo.ln() + slope * (w11 - lo)),
                float(slope * w01) * math.sqrt(2.0)]


@given(seeds, st.sampled_from([1.0, 1e2, 1e4]), st.sampled_from([1e-3, 1.0, 1e3]))
def test_log_congruent_matches_the_exact_log_of_the_congruent_matrix(seed, cond, scale):
    from spd_envs.geometry.kernels import congruence_matrix, vec

    rng = np.random.default_rng(seed)
    x = mf.random_spd(2, 4, rng=seed, cond=cond) * scale
    x[:, 1, 0] = x[:, 0, 1]
    a = rng.normal(size=(3, 2, 2)) + 2.0 * np.eye(2)
    log_det = np.log(np.linalg.det(x))[None] + 2.0 * np.log(np.abs(np.linalg.det(a)))[:, None]
    got = _spd2.log_congruent(congruence_matrix(a), vec(x).T.copy(), log_det)
    ref = np.array([[exact_log_congruent(ak, xn) for xn in x] for ak in a])
    np.testing.assert_allclose(np.swapaxes(got, -1, -2), ref, rtol=0,
                               atol=1e-12 * max(1.0, np.abs(ref).max()))


def test_congruence_matrix_maps_mandel_vectors_of_the_congruence():
    rng = np.random.default_rng(3)
    a = rng.normal(size=(5, 2, 2))
    x = mf.random_spd(2, 5, rng=4, cond=1e3)
    got = np.einsum("kij,kj->ki", _spd2.congruence_matrix(a), mf.vec(x))
    np.testing.assert_allclose(got, mf.vec(a @ x @ np.swapaxes(a, -1, -2)), rtol=1e-13,
                               atol=1e-13 * np.abs(x).max())


@given(seeds, st.sampled_from([1.0, 1e2, 1e4]))
def test_log_mandel_is_the_log_congruent_of_the_identity_and_works_in_place(seed, cond):
    from spd_envs.geometry.kernels import vec

    x = mf.random_spd(2, 6, rng=seed, cond=cond)
    x[:, 1, 0] = x[:, 0, 1]
    rows = vec(x).T.copy()
    log_det = np.log(np.linalg.det(x))
    want = _spd2.log_congruent(np.eye(3)[None], rows, log_det[None])[0]
    got = _spd2.log_mandel(rows, log_det)
    assert got is rows  # the rows are overwritten by the result
    np.testing.assert_array_equal(got, want)
    np.testing.assert_allclose(got.T, mf.vec(mf.logm(x)), rtol=0, atol=1e-12 * np.log(cond + 2))


def test_log_congruent_of_multiples_of_the_identity_is_exact():
    from spd_envs.geometry.kernels import vec

    x = np.array([1.0, 2.0, 3.0])[:, None, None] * np.eye(2)
    got = _spd2.log_congruent(np.eye(3)[None], vec(x).T.copy(), np.log(x[:, 0, 0] ** 2)[None])
    np.testing.assert_array_equal(got[0].T, np.log(x[:, 0, 0])[:, None] * [1.0, 1.0, 0.0])


@given(seeds, st.sampled_from([1.0, 1e3, 1e8]))
def test_pauli_congruence_and_functions_match_the_matrix_products(seed, cond):
    s = mf.random_spd(2, 7, rng=seed, cond=cond)
    x = mf.random_spd(2, 7, rng=seed + 1, cond=cond)
    x[:, 1, 0] = x[:, 0, 1]
    s[:, 1, 0] = s[:, 0, 1]
    split = lambda a: tuple(np.ascontiguousarray(c) for c in _spd2.pauli(a).T)  # noqa: E731
    got = _spd2.from_pauli(np.stack(_spd2.pauli_congruence(split(s), split(x)), -1))
    ref = s @ x @ s
    np.testing.assert_allclose(got, ref, rtol=0, atol=1e-14 * np.abs(ref).max())
    w, v = np.linalg.eigh(x)
    for fn in (np.sqrt, np.log):
        (coords,) = _spd2.pauli_functions(split(x), (fn,))
        ref = (v * fn(w)[:, None, :]) @ np.swapaxes(v, -1, -2)
        atol = 1e-12 * cond * max(1.0, np.abs(ref).max())
        np.testing.assert_allclose(_spd2.from_pauli(np.stack(coords, -1)), ref, rtol=0, atol=atol)
    # a multiple of the identity: the spread term vanishes exactly
    (coords,) = _spd2.pauli_functions(split(np.broadcast_to(2.0 * np.eye(2), (1, 2, 2))), (np.log,))
    np.testing.assert_array_equal(np.stack(coords, -1), [[np.log(2.0), 0.0, 0.0]])


@given(seeds, conds, scales)
def test_positive_definite_is_the_sign_of_the_closed_form_small_eigenvalue(seed, cond, scale):
    # definite, indefinite, semi-definite and negative matrices of every scale; the
    # reference is the exact determinant and trace (Sylvester's criterion in rationals)
    rng = np.random.default_rng(seed)
    x = mf.random_spd(2, 8, rng=rng, cond=cond, scale=scale)
    shift = np.array([0.0, -1.0, -0.5, 0.5, -2.0, 0.0, 1.0, -1.0])[:, None, None]
    x = x + shift * x[:, :1, :1] * np.eye(2)
    x[5] = [[scale, scale], [scale, scale]]  # singular: not positive definite
    got = _spd2.positive_definite(x)
    exact = [exact_det(m) > 0 and Fraction(float(m[0, 0])) + Fraction(float(m[1, 1])) > 0
             for m in x]
    np.testing.assert_array_equal(got, exact)
    assert list(got) == list(_spd2.eig(x)[0] > 0)
    assert not _spd2.positive_definite(np.full((2, 2), np.nan))


@given(seeds, conds, scales)
def test_one_matrix_square_roots_are_the_array_kernels_bits(seed, cond, scale):
    """sqrt_invsqrt of one matrix runs eig and assemble in Python floats: the same
    operations, so the same bits (hypot from numpy, as in eig)."""
    from spd_envs.geometry import kernels

    x = mf.random_spd(2, rng=np.random.default_rng(seed), cond=cond, scale=scale)
    for m in (x, np.diag(np.diag(x)), np.diag(np.diag(x))[::-1, ::-1], x[0, 0] * np.eye(2)):
        reference = kernels.apply_many(m, (np.sqrt, kernels.inv_sqrt), name="x")
        one = _spd2.sqrt_invsqrt_one(m)
        if one is None:  # rescaled entries or a non-positive eigenvalue: the array path
            assert not 2.0**-400 < np.abs(m).max() < 2.0**400 or np.linalg.eigvalsh(m)[0] <= 0
            continue
        np.testing.assert_array_equal(one[0], reference[0])
        np.testing.assert_array_equal(one[1], reference[1])
        np.testing.assert_array_equal(kernels.sqrt_invsqrt(m, "x")[0], reference[0])


def test_one_matrix_square_roots_refuse_what_the_array_kernels_refuse():
    from spd_envs.geometry import kernels

    near = np.array([[1.0, 1.0 - 1e-9], [1.0 - 1e-9, 1.0]])  # the det's cancellation branch
    np.testing.assert_array_equal(_spd2.sqrt_invsqrt_one(near)[1],
                                  kernels.apply_many(near, (np.sqrt, kernels.inv_sqrt))[1])
    for bad in (np.array([[1.0, 2.0], [2.0, 1.0]]), np.diag([1.0, 0.0]), np.diag([-1.0, -2.0]),
                np.diag([np.nan, 1.0]), np.diag([1e-300, 1e300])):
        assert _spd2.sqrt_invsqrt_one(bad) is None
    with pytest.raises(ValueError, match=r"base must be symmetric positive definite; smallest"):
        kernels.sqrt_invsqrt(np.array([[1.0, 2.0], [2.0, 1.0]]), "base")
