"""A Gymnasium space of SPD matrices with bounded eigenvalues.

:class:`SPDSpace` is the action space of the mass-spring-damper: stiffness
matrices :math:`K = K^T` with :math:`\\lambda_{min} \\le \\lambda_i(K) \\le
\\lambda_{max}`. It works with Gymnasium's space utilities (``flatten``,
``unflatten``, ``flatdim``, ``flatten_space``): an element flattens to its
Mandel vector (:func:`spd_envs.manifold.vec`), which is invertible and
preserves the Frobenius norm.
"""

from __future__ import annotations

import copy
import math
from typing import Any, Sequence

import numpy as np
from gymnasium import spaces
from gymnasium.spaces import utils as space_utils
from gymnasium.vector import utils as vector_utils
from numpy.typing import NDArray

from spd_envs._validation import positive_float, positive_int, real_array
from spd_envs.geometry.kernels import mandel_indices
from spd_envs.geometry.spd2 import eigh_scalar
from spd_envs.manifold import SYMMETRY_RTOL

__all__ = ["SPDBatchSpace", "SPDSpace"]

#: Relative slack on the eigenvalue bounds, for round-off in ``V diag(w) V^T``.
EIG_RTOL = 1e-9


def _haar_orthogonal(rng: np.random.Generator, m: int) -> NDArray[np.float64]:
    """Haar-distributed orthogonal matrix (QR of a Gaussian, signs fixed by R)."""
    q, r = np.linalg.qr(rng.standard_normal((m, m)))
    return q * np.sign(np.diagonal(r))


class SPDSpace(spaces.Space[NDArray[np.float64]]):
    """Symmetric positive definite ``m x m`` matrices with bounded eigenvalues.

    .. math:: \\mathcal{K} = \\{K \\in \\mathbb{R}^{m \\times m} : K = K^T,\\
              \\lambda_{min} \\le \\lambda_i(K) \\le \\lambda_{max}\\}

    Parameters
    ----------
    m : int
        Matrix size, >= 1.
    min_eig, max_eig : float
        Eigenvalue bounds, ``0 < min_eig <= max_eig`` (N/m for a stiffness).
    seed : int or numpy.random.Generator, optional
        Seed of :meth:`sample`.

    Notes
    -----
    - :meth:`contains` accepts symmetry up to ``max|K - K^T| <= 1e-8 max|K|``
      and eigenvalues up to a relative ``1e-9`` outside the bounds (round-off
      of ``V diag(w) V^T``); :meth:`check` raises a ``ValueError`` that says
      which condition fails.
    - :meth:`sample` draws a Haar-random orientation and eigenvalues
      log-uniform in ``[min_eig, max_eig]``: scale-free, as stiffness is.
    - ``flatten`` gives the Mandel vector (diagonal first, then
      :math:`\\sqrt 2` times each superdiagonal); ``flatten_space`` is the
      ``Box`` of those vectors, with the diagonal in ``[min_eig, max_eig]`` and
      off-diagonal entries in :math:`\\pm (\\lambda_{max} - \\lambda_{min}) /
      \\sqrt 2` (a symmetric matrix with spectrum in ``[a, b]`` has
      :math:`|k_{ij}| \\le (b - a) / 2`).
    - Batched for vector environments by Gymnasium's ``batch_space`` as a
      :class:`SPDBatchSpace`: ``sample()`` is one ``(N, m, m)`` array and
      ``contains`` checks every matrix of a batch; ``iterate``,
      ``concatenate`` and ``create_empty_array`` split and stack batches.
    """

    def __init__(
        self,
        m: int,
        min_eig: float,
        max_eig: float,
        seed: int | np.random.Generator | None = None,
    ) -> None:
        m = positive_int(m, "m")
        min_eig = positive_float(min_eig, "min_eig")
        max_eig = positive_float(max_eig, "max_eig")
        if min_eig > max_eig:
            raise ValueError(
                f"min_eig must be <= max_eig; found min_eig={min_eig!r} > max_eig={max_eig!r}"
            )
        self.m = int(m)
        self.min_eig = float(min_eig)
        self.max_eig = float(max_eig)
        super().__init__(shape=(self.m, self.m), dtype=np.float64, seed=seed)

    @property
    def n(self) -> int:
        """Number of Mandel coordinates, ``m (m + 1) / 2``."""
        return self.m * (self.m + 1) // 2

    @property
    def is_np_flattenable(self) -> bool:
        """Elements flatten to Mandel vectors."""
        return True

    def sample(
        self, mask: Any | None = None, probability: Any | None = None
    ) -> NDArray[np.float64]:
        """Draw one matrix: Haar-random orientation, log-uniform eigenvalues.

        .. math:: K = Q \\,\\mathrm{diag}(\\lambda)\\, Q^T, \\quad
                  \\log \\lambda_i \\sim U(\\log \\lambda_{min}, \\log \\lambda_{max})
        """
        if mask is not None or probability is not None:
            raise ValueError(
                "SPDSpace.sample takes no mask or probability; found "
                f"mask={mask!r}, probability={probability!r}"
            )
        rng = self.np_random
        q = _haar_orthogonal(rng, self.m)
        log_w = rng.uniform(math.log(self.min_eig), math.log(self.max_eig), self.m)
        w = np.clip(np.exp(log_w), self.min_eig, self.max_eig)
        out = (q * w) @ q.T
        return 0.5 * (out + out.T)

    def eig(
        self, x: Any, name: str = "action"
    ) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
        """Validate ``x`` and return it symmetrized with its eigendecomposition.

        Parameters
        ----------
        x : array_like, shape (m, m)
            Candidate element.
        name : str
            Argument name used in error messages.

        Returns
        -------
        sym : ndarray, shape (m, m)
            :math:`(x + x^T) / 2`.
        w : ndarray, shape (m,)
            Eigenvalues in ascending order.
        v : ndarray, shape (m, m)
            Orthonormal eigenvectors (columns).

        Raises
        ------
        ValueError
            If ``x`` has the wrong shape, holds NaN or inf, is not symmetric,
            is not positive definite or has an eigenvalue outside the bounds.
        """
        m = self.m
        remedy = (
            "(wrap the environment in spd_envs.wrappers.ProjectAction to project "
            "actions onto the space, or use spd_envs.wrappers.TangentAction)"
        )
        arr = real_array(x, name, finite=False, copy=False)
        if arr.shape != (m, m):
            raise ValueError(
                f"{name} must be a ({m}, {m}) stiffness matrix; found shape {arr.shape}"
            )
        if not np.all(np.isfinite(arr)):
            raise ValueError(f"{name} must be finite; found NaN or inf in {arr.tolist()!r}")
        scale = float(np.max(np.abs(arr)))
        asym = float(np.max(np.abs(arr - arr.T)))
        if asym > SYMMETRY_RTOL * scale:
            raise ValueError(
                f"{name} must be symmetric; found max|K - K^T| / max|K| = "
                f"{asym / scale:.3g} > {SYMMETRY_RTOL:.0e} (symmetrize with (K + K^T) / 2) "
                f"{remedy}"
            )
        # halves first: (K + K^T) / 2 overflows to inf for entries near the largest float
        sym = 0.5 * arr + 0.5 * arr.T
        w, v = np.linalg.eigh(sym)
        if not w[0] > 0:
            raise ValueError(
                f"{name} must be positive definite; found smallest eigenvalue {w[0]:.6g} "
                f"{remedy}"
            )
        low_ok = w[0] >= self.min_eig * (1.0 - EIG_RTOL)
        if not (low_ok and w[-1] <= self.max_eig * (1.0 + EIG_RTOL)):
            bad = w[-1] if low_ok else w[0]
            raise ValueError(
                f"{name} must have eigenvalues in [{self.min_eig:g}, {self.max_eig:g}]; "
                f"found eigenvalue {bad:.6g} {remedy}"
            )
        return sym, w, v

    def eig_lists(self, x: Any, name: str = "action") -> tuple[list[float], list[list[float]]]:
        """:meth:`eig` as plain lists: ascending eigenvalues, eigenvectors as rows.

        The environment's fast path: checks on plain floats, and the closed
        form :func:`spd_envs.geometry.spd2.eigh_scalar` for ``m = 2``, and the
        detailed errors of :meth:`eig` for any invalid input.
        """
        m = self.m
        if type(x) is np.ndarray and x.shape == (m, m) and x.dtype.kind in "fiu":
            found = self._eig2(x) if m == 2 else self._eig_any(x)
            if found is not None:
                w, vecs = found
                if (
                    w[0] > 0.0
                    and w[0] >= self.min_eig * (1.0 - EIG_RTOL)
                    and w[-1] <= self.max_eig * (1.0 + EIG_RTOL)
                ):
                    return w, vecs
        _, w, v = self.eig(x, name)
        return w.tolist(), v.T.tolist()

    @staticmethod
    def _eig2(x: NDArray[Any]) -> tuple[list[float], list[list[float]]] | None:
        """Closed-form eigendecomposition of a finite, symmetric 2x2 (None otherwise)."""
        (k11, k12), (k21, k22) = x.tolist()
        if not (
            math.isfinite(k11) and math.isfinite(k12) and math.isfinite(k21) and math.isfinite(k22)
        ):
            return None
        if abs(k12 - k21) > SYMMETRY_RTOL * max(abs(k11), abs(k12), abs(k21), abs(k22)):
            return None
        lo, hi, c, s = eigh_scalar(k11, 0.5 * (k12 + k21), k22)
        return [lo, hi], [[-s, c], [c, s]]

    @staticmethod
    def _eig_any(x: NDArray[Any]) -> tuple[list[float], list[list[float]]] | None:
        """``eigh`` of a finite, symmetric matrix after checks on floats (None otherwise)."""
        rows = x.tolist()
        m = len(rows)
        flat = [value for row in rows for value in row]
        if not all(map(math.isfinite, flat)):
            return None
        scale = max(map(abs, flat))
        for i in range(m):
            for j in range(i + 1, m):
                if abs(rows[i][j] - rows[j][i]) > SYMMETRY_RTOL * scale:
                    return None
        w, v = np.linalg.eigh(0.5 * (x + x.T))
        return w.tolist(), v.T.tolist()

    def check(self, x: Any, name: str = "action") -> NDArray[np.float64]:
        """Validate ``x`` (see :meth:`eig`) and return it symmetrized as float64."""
        return self.eig(x, name)[0]

    def contains(self, x: Any) -> bool:
        """Whether ``x`` is a real ``(m, m)`` symmetric matrix with eigenvalues in bounds
        (complex arrays are not contained, even with a zero imaginary part)."""
        try:
            self.eig(x)
        except ValueError:
            return False
        return True

    def project(self, x: Any, name: str = "action") -> NDArray[np.float64]:
        """Nearest element in Frobenius norm of a finite square matrix.

        .. math:: P(X) = V \\,\\mathrm{clip}(\\Lambda, \\lambda_{min},
                  \\lambda_{max})\\, V^T, \\quad V \\Lambda V^T = (X + X^T) / 2

        (the symmetric part is the nearest symmetric matrix; clipping the
        spectrum is then the Frobenius projection onto the convex set of
        symmetric matrices with spectrum in the bounds).

        Raises
        ------
        ValueError
            On a wrong shape or non-finite entries (nothing to project).
        """
        m = self.m
        arr = real_array(x, name, finite=False, copy=False)
        if arr.shape != (m, m):
            raise ValueError(f"{name} must have shape ({m}, {m}); found shape {arr.shape}")
        if not np.all(np.isfinite(arr)):
            raise ValueError(f"{name} must be finite to be projected; found NaN or inf")
        w, v = np.linalg.eigh(0.5 * (arr + arr.T))
        out = (v * np.clip(w, self.min_eig, self.max_eig)) @ v.T
        return 0.5 * (out + out.T)

    def to_jsonable(self, sample_n: Sequence[NDArray[np.float64]]) -> list[list[list[float]]]:
        """Nested lists, one ``m x m`` list per sample."""
        return [np.asarray(s, dtype=np.float64).tolist() for s in sample_n]

    def from_jsonable(self, sample_n: Sequence[Any]) -> list[NDArray[np.float64]]:
        """Inverse of :meth:`to_jsonable`."""
        return [np.asarray(s, dtype=np.float64) for s in sample_n]

    def __repr__(self) -> str:
        return f"SPDSpace({self.m}, min_eig={self.min_eig:g}, max_eig={self.max_eig:g})"

    def __eq__(self, other: object) -> bool:
        return (
            isinstance(other, SPDSpace)
            and other.m == self.m
            and other.min_eig == self.min_eig
            and other.max_eig == self.max_eig
        )

    __hash__ = None  # type: ignore[assignment]


@space_utils.flatdim.register(SPDSpace)
def _flatdim_spd(space: SPDSpace) -> int:
    return space.n


@space_utils.flatten.register(SPDSpace)
def _flatten_spd(space: SPDSpace, x: NDArray[np.float64]) -> NDArray[np.float64]:
    row, col, weight = mandel_indices(space.m)
    return real_array(x, "x", finite=False, copy=False)[row, col] * weight


@space_utils.unflatten.register(SPDSpace)
def _unflatten_spd(space: SPDSpace, x: NDArray[Any]) -> NDArray[np.float64]:
    row, col, weight = mandel_indices(space.m)
    flat = real_array(x, "x", finite=False, copy=False)
    if flat.shape != (space.n,):
        raise ValueError(
            f"x must be a Mandel vector of shape ({space.n},) for {space!r}; found {flat.shape}"
        )
    out = np.zeros((space.m, space.m))
    out[row, col] = flat / weight
    out[col, row] = flat / weight
    return out


@space_utils.flatten_space.register(SPDSpace)
def _flatten_space_spd(space: SPDSpace) -> spaces.Box:
    row, col, _ = mandel_indices(space.m)
    off = (space.max_eig - space.min_eig) / math.sqrt(2.0)
    low = np.where(row == col, space.min_eig, -off)
    high = np.where(row == col, space.max_eig, off)
    return spaces.Box(low=low, high=high, dtype=np.float64, seed=space.np_random)


class SPDBatchSpace(spaces.Space[NDArray[np.float64]]):
    """A batch of ``n`` matrices of one :class:`SPDSpace`: arrays of shape ``(n, m, m)``.

    What ``gymnasium.vector.utils.batch_space(SPDSpace(...), n)`` returns, the
    ``action_space`` of a vector environment whose ``single_action_space`` is an
    :class:`SPDSpace`.

    Parameters
    ----------
    space : SPDSpace
        The space of each matrix.
    n : int
        Batch size, >= 1.
    seed : int or numpy.random.Generator, optional
        Seed of :meth:`sample`.
    """

    def __init__(self, space: SPDSpace, n: int,
                 seed: int | np.random.Generator | None = None) -> None:
        if not isinstance(space, SPDSpace):
            raise TypeError(f"space must be an SPDSpace; found {type(space).__name__}")
        self.space = space
        self.n = positive_int(n, "n")
        super().__init__(shape=(self.n, space.m, space.m), dtype=np.float64, seed=seed)

    @property
    def is_np_flattenable(self) -> bool:
        """Each matrix flattens to its Mandel vector."""
        return True

    def sample(
        self, mask: Any | None = None, probability: Any | None = None
    ) -> NDArray[np.float64]:
        """Draw ``n`` independent matrices as :meth:`SPDSpace.sample` does, shape ``(n, m, m)``."""
        if mask is not None or probability is not None:
            raise ValueError(
                "SPDBatchSpace.sample takes no mask or probability; found "
                f"mask={mask!r}, probability={probability!r}"
            )
        one = SPDSpace(self.space.m, self.space.min_eig, self.space.max_eig, seed=self.np_random)
        return np.stack([one.sample() for _ in range(self.n)])

    def check(self, x: Any, name: str = "actions") -> NDArray[np.float64]:
        """Validate a batch and return it symmetrized as float64, shape ``(n, m, m)``.

        Raises
        ------
        ValueError
            If ``x`` is not of shape ``(n, m, m)``, or on the first matrix that
            :meth:`SPDSpace.check` refuses, named ``name[i]``.
        """
        arr = real_array(x, name, finite=False, copy=False)
        if arr.shape != self.shape:
            raise ValueError(
                f"{name} must be a batch of {self.n} matrices, shape {self.shape}; "
                f"found shape {arr.shape}"
            )
        return np.stack([self.space.check(arr[i], f"{name}[{i}]") for i in range(self.n)])

    def contains(self, x: Any) -> bool:
        """Whether ``x`` is an ``(n, m, m)`` array of elements of :attr:`space`."""
        try:
            arr = real_array(x, "x", finite=False, copy=False)
        except ValueError:
            return False
        return arr.shape == self.shape and all(self.space.contains(k) for k in arr)

    def to_jsonable(self, sample_n: Sequence[NDArray[np.float64]]) -> list[Any]:
        """Nested lists, one ``n x m x m`` list per batch."""
        return [np.asarray(s, dtype=np.float64).tolist() for s in sample_n]

    def from_jsonable(self, sample_n: Sequence[Any]) -> list[NDArray[np.float64]]:
        """Inverse of :meth:`to_jsonable`."""
        return [np.asarray(s, dtype=np.float64) for s in sample_n]

    def __repr__(self) -> str:
        return f"SPDBatchSpace({self.space!r}, n={self.n})"

    def __eq__(self, other: object) -> bool:
        return isinstance(other, SPDBatchSpace) and other.n == self.n and other.space == self.space

    __hash__ = None  # type: ignore[assignment]


@vector_utils.batch_space.register(SPDSpace)
def _batch_spd(space: SPDSpace, n: int = 1) -> SPDBatchSpace:
    return SPDBatchSpace(space, n, seed=copy.deepcopy(space.np_random))


@vector_utils.iterate.register(SPDBatchSpace)
def _iterate_spd(space: SPDBatchSpace, items: Any) -> Any:
    # no dtype: a complex or string batch reaches each env as it is, to be refused there
    return iter(np.asarray(items))


@vector_utils.concatenate.register(SPDSpace)
def _concatenate_spd(space: SPDSpace, items: Any, out: NDArray[np.float64]) -> NDArray[np.float64]:
    return np.stack(items, axis=0, out=out)


@vector_utils.create_empty_array.register(SPDSpace)
def _empty_spd(space: SPDSpace, n: int = 1, fn: Any = np.zeros) -> NDArray[np.float64]:
    return fn((n, space.m, space.m), dtype=np.float64)


@space_utils.flatdim.register(SPDBatchSpace)
def _flatdim_spd_batch(space: SPDBatchSpace) -> int:
    return space.n * space.space.n


@space_utils.flatten.register(SPDBatchSpace)
def _flatten_spd_batch(space: SPDBatchSpace, x: NDArray[np.float64]) -> NDArray[np.float64]:
    batch = real_array(x, "x", finite=False, copy=False)
    return np.concatenate([_flatten_spd(space.space, k) for k in batch])
