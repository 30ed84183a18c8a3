"""Panda-LASA manipulability: 3x3 manipulability profiles of a 7-joint arm drawing LASA.

A curved SPD benchmark, generated here, deterministically, from the LASA handwriting
dataset (Khansari-Zadeh & Billard, IEEE T-RO 2011, read by
:mod:`evaluation.datasets.lasa`, optional extra ``lasa``) and the package's Panda
(:mod:`spd_envs.robot.kinematics`, optional extra ``robot``):

1. **Path.** The 7 drawings of a shape (LASA units, 1,000 samples each) are scaled
   together, keeping their aspect, so that their joint bounding box fits a square of
   side :data:`SIDE` = 0.3 m, centred at :data:`PLANE_CENTER` = (0.5, 0, 0.45) m in
   the vertical plane :math:`x` = 0.5 m in front of the arm (LASA's first axis along
   the world :math:`y`, its second along :math:`z`). Sample :math:`i` is at
   :math:`t_i = 0.003\\, i` s (:data:`DT`, R-LASA's step).
2. **Redundancy.** Demonstration :math:`k = 0, \\dots, 6` resolves the arm's four
   redundant degrees of freedom towards its own rest posture
   :math:`q_{rest,k} = q_{home} + c_k\\, \\delta`, with :math:`c_k` evenly spaced in
   [-1, 1] and :math:`\\delta` = :data:`POSTURE_DIRECTION` (the base, upper-arm,
   fore-arm and wrist rotations: the elbow swings and the wrist turns from one
   demonstration to the next).
3. **Motion.** The arm starts at the stationary point of the posture on the
   self-motion manifold of the path's first point (:data:`IK_ITERATIONS` steps of a
   damped least-squares tip correction plus the posture gradient in its null space),
   then follows the path by resolved-rate control at the sample rate,

   .. math:: \\dot q = J^{+} (\\dot x_d + K_p (x_d - x)) + (I - J^{+} J) K_q (q_{rest,k} - q),

   :math:`K_p` = 50 /s, :math:`K_q` = 5 /s, :math:`\\dot x_d` central differences of
   the path, Euler steps of :data:`DT` (Liegeois 1977; the tip stays within a
   millimetre of the path).
4. **Sample.** :math:`X_i = J_p(q_i) J_p(q_i)^T`, the translational velocity
   manipulability of the tool tip (m^2/rad^2), 3 x 3.

Every demonstration ends where its drawing ends, at the shape's goal point, but with
its own posture, so the 7 final ellipsoids differ (the first and last
demonstrations' by 0.2 to 0.3 in affine-invariant distance): a method is given the
held-out demonstration's start and goal.
:func:`curvature` quantifies how far the profiles are from the flat case R-LASA is.
"""

from __future__ import annotations

import hashlib
import os
import time
from collections.abc import Sequence
from functools import lru_cache
from pathlib import Path

import numpy as np
import pandas as pd
from numpy.typing import ArrayLike, NDArray

from evaluation.datasets import lasa
from evaluation.experiments.rlasa.dataset import SHAPES
from spd_envs import Demonstration, manifold

__all__ = [
    "DT",
    "arm",
    "IK_ITERATIONS",
    "N_DEMOS",
    "N_SAMPLES",
    "PLANE_CENTER",
    "POSTURE_DIRECTION",
    "SHAPES",
    "SIDE",
    "cache_dir",
    "curvature",
    "curvature_table",
    "generate",
    "inverse_kinematics",
    "load",
    "paths",
    "prepare",
    "rest_postures",
]

#: Demonstrations per shape (all of LASA's drawings).
N_DEMOS = lasa.N_DEMOS
#: Samples per demonstration (LASA's native count).
N_SAMPLES = lasa.N_NATIVE
#: Sample period, seconds.
DT = 0.003
#: Centre of the drawing square, metres (world frame of the arm's base).
PLANE_CENTER: tuple[float, float, float] = (0.5, 0.0, 0.45)
#: Side of the square the shape's 7 drawings fill, metres.
SIDE = 0.3
#: :math:`\delta`, radians: demonstration k rests at q_home + c_k delta, c_k in [-1, 1].
POSTURE_DIRECTION: tuple[float, ...] = (0.5, 0.0, 1.0, 0.0, -1.0, 0.0, 0.8)
#: Steps of the initial inverse kinematics.
IK_ITERATIONS = 300
#: Gains of the resolved-rate control that draws the path, 1/s.
POSITION_GAIN = 50.0
POSTURE_GAIN = 5.0
_IK_DAMPING = 1e-3
_IK_POSTURE_STEP = 0.5
_RECIPE_VERSION = 1


def _check_shape(shape: str) -> str:
    if shape not in SHAPES:
        raise ValueError(f"shape must be one of the LASA shapes {list(SHAPES)}; found {shape!r}")
    return shape


def paths(shape: str) -> NDArray[np.float64]:
    """The 7 tip paths of a shape in the drawing plane (step 1 of the recipe).

    Returns
    -------
    ndarray, shape (7, 1000, 3)
        Metres, world frame.
    """
    _, pos, _ = lasa._raw(_check_shape(shape))
    flat = pos.reshape(-1, 2)
    lo, hi = flat.min(axis=0), flat.max(axis=0)
    uv = (pos - 0.5 * (lo + hi)) * (SIDE / float(np.max(hi - lo)))
    out = np.empty(pos.shape[:2] + (3,))
    out[..., 0] = PLANE_CENTER[0]
    out[..., 1] = PLANE_CENTER[1] + uv[..., 0]
    out[..., 2] = PLANE_CENTER[2] + uv[..., 1]
    return out


def rest_postures(q_home: ArrayLike) -> NDArray[np.float64]:
    """:math:`q_{rest,k} = q_{home} + c_k \\delta`, shape (7, 7) (step 2 of the recipe)."""
    c = np.linspace(-1.0, 1.0, N_DEMOS)
    return np.asarray(q_home, dtype=np.float64) + c[:, None] * np.asarray(POSTURE_DIRECTION)


def _pinv(jt: NDArray[np.float64], damping: float = 0.0) -> NDArray[np.float64]:
    gram = jt @ np.swapaxes(jt, -1, -2)
    if damping:
        gram = gram + damping**2 * np.eye(gram.shape[-1])
    return np.swapaxes(np.linalg.solve(gram, jt), -1, -2)


def _apply(a: NDArray[np.float64], v: NDArray[np.float64]) -> NDArray[np.float64]:
    return (a @ v[..., None])[..., 0]


def inverse_kinematics(points: ArrayLike, rest: ArrayLike, kinematics) -> NDArray[np.float64]:
    """Configurations reaching ``points`` (B, 3) nearest their ``rest`` postures (B, n).

    The stationary point of the posture on the self-motion manifold of each point,
    by :data:`IK_ITERATIONS` steps of a damped least-squares tip correction plus the
    posture gradient in its null space, from the rest posture (step 3 of the recipe).
    """
    target = np.asarray(points, dtype=np.float64)
    rest = np.asarray(rest, dtype=np.float64)
    eye = np.eye(rest.shape[-1])
    q = rest.copy()
    for _ in range(IK_ITERATIONS):
        x, jac = kinematics(q)
        jt = jac[:, :3]
        proj = eye - _pinv(jt) @ jt
        q = q + _apply(_pinv(jt, _IK_DAMPING), target - x) \
            + _apply(proj, _IK_POSTURE_STEP * (rest - q))
    return q


def generate(
    tip_paths: ArrayLike, rest: ArrayLike, kinematics, *, dt: float = DT
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Joint and tip trajectories drawing ``tip_paths`` (steps 3 of the recipe), batched.

    Parameters
    ----------
    tip_paths : array_like, shape (B, T, 3)
    rest : array_like, shape (B, n)
        Rest posture of each path.
    kinematics : callable
        ``kinematics(q (B, n)) -> (tips (B, 3), geometric Jacobians (B, 6, n))``,
        :class:`spd_envs.robot.kinematics.BatchKinematics`.
    dt : float

    Returns
    -------
    q, tip : ndarray, shapes (B, T, n) and (B, T, 3)
    """
    path = np.asarray(tip_paths, dtype=np.float64)
    rest = np.asarray(rest, dtype=np.float64)
    n_batch, n_steps, _ = path.shape
    n = rest.shape[-1]
    eye = np.eye(n)
    q = inverse_kinematics(path[:, 0], rest, kinematics)
    velocity = np.gradient(path, dt, axis=1)
    qs = np.empty((n_batch, n_steps, n))
    tips = np.empty((n_batch, n_steps, 3))
    for i in range(n_steps):
        x, jac = kinematics(q)
        jt = jac[:, :3]
        qs[:, i], tips[:, i] = q, x
        jp = _pinv(jt)
        qdot = _apply(jp, velocity[:, i] + POSITION_GAIN * (path[:, i] - x)) \
            + _apply(eye - jp @ jt, POSTURE_GAIN * (rest - q))
        q = q + qdot * dt
    return qs, tips


def arm():
    """The package's Panda and its :class:`~spd_envs.robot.kinematics.BatchKinematics`."""
    panda, kinematics, _ = _arm()
    return panda, kinematics


@lru_cache(maxsize=1)
def _arm():
    from spd_envs.robot.kinematics import BatchKinematics, PandaModel, default_model_path

    panda = PandaModel()
    return panda, BatchKinematics(panda.model, panda.site), default_model_path()


def cache_dir() -> Path:
    """Where generated shapes are kept: ``$SPD_DMP_CACHE`` or ``~/.cache/spd-dmp``.

    A subfolder is named by a hash of the recipe's constants and the arm's model
    file, so a changed recipe never reads stale data.
    """
    root = os.environ.get("SPD_DMP_CACHE") or Path.home() / ".cache" / "spd-dmp"
    _, _, model_path = _arm()
    recipe = repr((_RECIPE_VERSION, N_SAMPLES, DT, PLANE_CENTER, SIDE, POSTURE_DIRECTION,
                   IK_ITERATIONS, POSITION_GAIN, POSTURE_GAIN, _IK_DAMPING, _IK_POSTURE_STEP))
    digest = hashlib.sha256(recipe.encode() + Path(model_path).read_bytes()).hexdigest()[:12]
    return Path(root) / f"panda-lasa-{digest}"


def _file(shape: str) -> Path:
    return cache_dir() / f"{shape}.npy"


def prepare(shapes: Sequence[str] = SHAPES) -> float:
    """Generate the shapes not yet in :func:`cache_dir`, in one batch; return the seconds.

    All missing shapes' 7 x len(shapes) demonstrations are drawn together (the
    arm's kinematics evaluated for the whole batch at each step), then each
    shape's joint angles are saved. Call it once before spreading work over
    processes; :func:`load` calls it for a shape that is missing.

    Raises
    ------
    ValueError
        On a name not in :data:`SHAPES`.
    RuntimeError
        If the arm leaves its joint limits (a recipe that does not suit the model).
    """
    missing = [s for s in dict.fromkeys(_check_shape(s) for s in shapes) if not _file(s).exists()]
    if not missing:
        return 0.0
    tic = time.perf_counter()
    panda, kinematics, _ = _arm()
    path = np.concatenate([paths(s) for s in missing])
    rest = np.tile(rest_postures(panda.q_home), (len(missing), 1))
    qs, _ = generate(path, rest, kinematics)
    if np.any(qs < panda.q_min) or np.any(qs > panda.q_max):
        raise RuntimeError("the arm left its joint limits drawing the shapes; the recipe's "
                           "plane or postures do not suit this model")
    folder = cache_dir()
    folder.mkdir(parents=True, exist_ok=True)
    for k, shape in enumerate(missing):
        partial = folder / f".{shape}.{os.getpid()}.npy"
        np.save(partial, qs[k * N_DEMOS:(k + 1) * N_DEMOS])
        os.replace(partial, _file(shape))  # atomic: a concurrent reader sees all or nothing
    return time.perf_counter() - tic


@lru_cache(maxsize=8)
def _generated(shape: str) -> tuple[NDArray, NDArray, NDArray, NDArray]:
    if not _file(shape).exists():
        prepare([shape])
    qs = np.load(_file(shape))
    _, kinematics, _ = _arm()
    tips, jac = kinematics(qs.reshape(-1, qs.shape[-1]))
    jt = jac[:, :3]
    X = _symmetric(jt @ np.swapaxes(jt, -1, -2)).reshape(qs.shape[:2] + (3, 3))
    tips = tips.reshape(qs.shape[:2] + (3,))
    path = paths(shape)
    for arr in (path, qs, tips, X):
        arr.flags.writeable = False
    return path, qs, tips, X


def _symmetric(x: NDArray[np.float64]) -> NDArray[np.float64]:
    return 0.5 * (x + np.swapaxes(x, -1, -2))


def load(shape: str) -> list[Demonstration]:
    """The 7 demonstrations of a shape (recipe in the module docstring).

    Read from :func:`cache_dir`, generated there first if missing
    (:func:`prepare`); the last eight shapes are kept in memory.

    Returns
    -------
    list of 7 Demonstration
        ``t`` = 0.003 i; ``X`` the tip's 3 x 3 manipulability, ``positions`` the
        tip (m); ``meta``: ``dataset`` ("Panda-LASA"), ``shape``, ``demo``, ``q``
        (1000, 7) joint angles, ``path`` (1000, 3) the drawn target, ``rest_posture``.

    Raises
    ------
    ValueError
        On a name not in :data:`SHAPES`.
    ImportError
        Without the optional extras ``lasa`` or ``robot``.
    """
    path, qs, tips, X = _generated(_check_shape(shape))
    panda, _, _ = _arm()
    rest = rest_postures(panda.q_home)
    t = DT * np.arange(N_SAMPLES)
    return [
        Demonstration(t=t, X=X[k], positions=tips[k],
                      meta={"dataset": "Panda-LASA", "shape": shape, "demo": k, "q": qs[k],
                            "path": path[k], "rest_posture": rest[k]})
        for k in range(N_DEMOS)
    ]


def curvature(profiles: ArrayLike, goals: ArrayLike | None = None) -> dict[str, float]:
    """How far SPD profiles are from the flat case, where the metric would not matter.

    For samples :math:`X_i` and the goal :math:`G` of their profile (its last sample
    by default):

    - ``distance_gap``: the mean of
      :math:`|d_{AI}(X_i, G) - d_{LE}(X_i, G)| / d_{AI}(X_i, G)` over the samples
      away from the goal. Zero when every sample commutes with the goal; then
      :math:`\\mathrm{Log}_G` is an affine image of :math:`\\log`, as on R-LASA;
    - ``commutator``: the mean of :math:`\\|X_i G - G X_i\\|_F / (\\|X_i\\|_F \\|G\\|_F)`,
      zero exactly when every sample commutes with its goal (R-LASA's goal is 100 I).

    Parameters
    ----------
    profiles : array_like, shape (K, T, m, m)
    goals : array_like, shape (K, m, m), optional

    Returns
    -------
    dict of float
    """
    X = manifold.check_spd(profiles, "profiles")
    if X.ndim != 4:
        raise ValueError(f"profiles must have shape (K, T, m, m); found {X.shape}")
    G = X[:, -1] if goals is None else manifold.check_spd(goals, "goals")
    Gb = G[:, None]
    d_ai = manifold.affine_invariant(Gb, X)
    d_le = manifold.log_euclidean(Gb, X)
    away = d_ai > 1e-9 * max(1.0, float(d_ai.max()))
    gap = np.abs(d_ai - d_le)[away] / d_ai[away]
    comm = np.linalg.norm(X @ Gb - Gb @ X, axis=(-2, -1)) / (
        np.linalg.norm(X, axis=(-2, -1)) * np.linalg.norm(Gb, axis=(-2, -1)))
    return {
        "distance_gap": float(gap.mean()) if gap.size else 0.0,
        "commutator": float(comm.mean()),
    }


def curvature_table(shapes: tuple[str, ...] | list[str] = SHAPES) -> pd.DataFrame:
    """:func:`curvature` of every shape, beside the same statistics on R-LASA's."""
    from evaluation.experiments.rlasa import dataset as rlasa

    rows = []
    for shape in shapes:
        ours = curvature(np.stack([d.X for d in load(shape)]))
        theirs = curvature(np.stack([d.X for d in rlasa.load(shape)]))
        rows.append({"shape": shape, **ours, **{f"rlasa_{k}": v for k, v in theirs.items()}})
    return pd.DataFrame(rows)
