"""R-LASA SPD: the LASA handwriting shapes re-encoded as 2x2 SPD trajectories.

The benchmark of the SPD-skill methods that followed geometry-aware DMPs
(SDS-RM: Saveriano, Abu-Dakka & Kyrki, "Learning stable robotic skills on
Riemannian manifolds", RAS 2023; RiemannianFlow: Wang, Saveriano & Abu-Dakka,
"Learning deep robotic skills on Riemannian manifolds", IEEE Access 2022). Its
published files are generated here from the LASA handwriting dataset
(Khansari-Zadeh & Billard, IEEE T-RO 2011) as read by
:mod:`evaluation.datasets.lasa` (optional extra ``lasa``), by this recipe:

1. Demonstration :math:`k = 0, \\dots, 3` of a shape takes the LASA drawings
   :math:`a = 2k \\bmod 7` and :math:`b = (2k + 1) \\bmod 7`, i.e. the pairs
   (0, 1), (2, 3), (4, 5), (6, 0) (:data:`DRAWING_PAIRS`).
2. Its tangent vector at sample :math:`i` is
   :math:`v_i = (a_{x,i}, a_{y,i}, b_{x,i})`, LASA units, unchanged, all
   1,000 native samples. Every LASA drawing ends at the origin, so every
   :math:`v` ends at 0.
3. :math:`v` is the Mandel vector :math:`(V_{11}, V_{22}, \\sqrt2 V_{12})` of a
   tangent vector :math:`V` at the goal :math:`G = 100 I`, and the sample is
   :math:`X_i = \\mathrm{Exp}_G(V_i) = G^{1/2} \\exp(G^{-1/2} V_i G^{-1/2})
   G^{1/2} = 100 \\exp(V_i / 100)`; every demonstration ends at :math:`G`.
4. The time step is 0.003 s for every shape (LASA's own time stamps are not
   used): :math:`t_i = 0.003\\, i`.

This reproduces the published ``<shape>_SPD.mat`` files (fields ``tsPos``
exactly, ``spd`` to 1.2e-13, ``dt`` = 0.003) for all 30 shapes.

Since :math:`G` is a multiple of the identity,
:math:`\\mathrm{Log}_G X = 100 \\log(X / 100) = 100 \\log X - 100 \\ln(100) I`:
the tangent coordinates at the goal are an affine image of the Log-Euclidean
coordinates :math:`vec(\\log X)`, and the Euclidean distance of tangent vectors
is exactly 100 times the Log-Euclidean distance (:func:`tangent`). The
benchmark therefore cannot tell a geometry-aware method from a Log-Euclidean
one (see ``docs/rlasa.md``).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from evaluation.datasets import lasa
from spd_envs import Demonstration, manifold

__all__ = [
    "DRAWING_PAIRS",
    "DT",
    "GOAL_SCALE",
    "N_DEMOS",
    "N_SAMPLES",
    "SHAPES",
    "from_tangent",
    "goal",
    "load",
    "shapes",
    "tangent",
    "tangent_vectors",
]

#: The 30 shapes in the published order (the index of SDS-RM's loader, 1-30).
SHAPES: tuple[str, ...] = (
    "Angle", "BendedLine", "CShape", "GShape", "heee", "JShape", "Khamesh", "LShape",
    "NShape", "PShape", "RShape", "Saeghe", "Sharpc", "Sine", "Snake", "Spoon", "Sshape",
    "Trapezoid", "Worm", "WShape", "Zshape", "JShape_2", "Leaf_1", "Leaf_2",
    "DoubleBendedLine", "Line", "Multi_Models_1", "Multi_Models_2", "Multi_Models_3",
    "Multi_Models_4",
)
#: Demonstrations per shape.
N_DEMOS = 4
#: Samples per demonstration (LASA's native count).
N_SAMPLES = lasa.N_NATIVE
#: Time step of every demonstration, seconds.
DT = 0.003
#: The goal is ``GOAL_SCALE * I``.
GOAL_SCALE = 100.0
#: LASA drawings (a, b) behind demonstration k: a gives V11 and V22, b gives V12.
DRAWING_PAIRS: tuple[tuple[int, int], ...] = tuple(
    ((2 * k) % lasa.N_DEMOS, (2 * k + 1) % lasa.N_DEMOS) for k in range(N_DEMOS)
)


def shapes() -> list[str]:
    """The 30 shape names in the published order (:data:`SHAPES`)."""
    return list(SHAPES)


def _check_shape(shape: str) -> str:
    if shape not in SHAPES:
        raise ValueError(
            f"shape must be one of the R-LASA shapes {list(SHAPES)}; found {shape!r}"
        )
    return shape


def goal(m: int = 2) -> NDArray[np.float64]:
    """The common goal :math:`G = 100 I` of every demonstration."""
    return GOAL_SCALE * np.eye(m)


def tangent(X: ArrayLike) -> NDArray[np.float64]:
    """Tangent coordinates at the goal: :math:`vec(\\mathrm{Log}_G X)`, LASA units.

    .. math:: vec(\\mathrm{Log}_G X) = 100\\, vec(\\log(X / 100))
              = 100\\, vec(\\log X) - 100 \\ln(100)\\, vec(I)

    (:math:`G = 100 I`, Mandel vectorization), so
    :math:`\\|tangent(X_1) - tangent(X_2)\\| = 100\\, d_{LE}(X_1, X_2)`.

    Parameters
    ----------
    X : array_like, shape (..., 2, 2)
        SPD matrices.

    Returns
    -------
    ndarray, shape (..., 3)
    """
    return GOAL_SCALE * manifold.vec(manifold.logm(np.asarray(X, dtype=np.float64) / GOAL_SCALE))


def from_tangent(v: ArrayLike) -> NDArray[np.float64]:
    """Inverse of :func:`tangent`: :math:`\\mathrm{Exp}_G(mat(v)) = 100 \\exp(mat(v) / 100)`.

    Parameters
    ----------
    v : array_like, shape (..., 3)
        Mandel coordinates :math:`(V_{11}, V_{22}, \\sqrt2 V_{12})`, LASA units.

    Returns
    -------
    ndarray, shape (..., 2, 2)
    """
    return GOAL_SCALE * manifold.expm(manifold.mat(v) / GOAL_SCALE)


def tangent_vectors(shape: str) -> NDArray[np.float64]:
    """The published ``tsPos`` of a shape: :math:`v_i = (a_{x,i}, a_{y,i}, b_{x,i})`.

    Returns
    -------
    ndarray, shape (4, 1000, 3)
        LASA units; demonstration k uses the drawings ``DRAWING_PAIRS[k]``.

    Raises
    ------
    ValueError
        On a name not in :data:`SHAPES`.
    ImportError
        Without the optional extra ``lasa``.
    """
    _, positions, _ = lasa._raw(_check_shape(shape))
    return np.stack(
        [np.column_stack([positions[a, :, 0], positions[a, :, 1], positions[b, :, 0]])
         for a, b in DRAWING_PAIRS]
    )


def load(shape: str) -> list[Demonstration]:
    """The 4 demonstrations of an R-LASA shape (recipe in the module docstring).

    Parameters
    ----------
    shape : str
        A name from :func:`shapes`.

    Returns
    -------
    list of 4 Demonstration
        1,000 samples each on :math:`t_i = 0.003\\, i`; ``X`` the SPD samples,
        ``positions`` the pen positions of drawing ``a`` (LASA units, equal to
        the first two tangent coordinates); ``meta`` with ``dataset``
        ("R-LASA"), ``shape``, ``demo``, ``drawings`` ``(a, b)``, ``tangent``
        (1000, 3), the published ``tsPos``, and ``tangent_velocity`` (1000, 3),
        the published ``tsVel`` (forward differences over ``dt``, 0 at the end).

    Raises
    ------
    ValueError
        On a name not in :data:`SHAPES`.
    ImportError
        Without the optional extra ``lasa`` (the message gives the install command).
    """
    vectors = tangent_vectors(shape)
    t = DT * np.arange(N_SAMPLES)
    demos = []
    for k, v in enumerate(vectors):
        velocity = np.zeros_like(v)
        velocity[:-1] = np.diff(v, axis=0) / DT
        for arr in (v, velocity):
            arr.flags.writeable = False
        demos.append(
            Demonstration(
                t=t,
                X=from_tangent(v),
                positions=v[:, :2],
                meta={
                    "dataset": "R-LASA",
                    "shape": shape,
                    "demo": k,
                    "drawings": DRAWING_PAIRS[k],
                    "tangent": v,
                    "tangent_velocity": velocity,
                    "goal_scale": GOAL_SCALE,
                },
            )
        )
    return demos
