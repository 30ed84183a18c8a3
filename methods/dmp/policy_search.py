"""Policy search on the forcing term of an SPD-DMP: exploration that stays on the manifold.

The parameters are the forcing-term weights of a fitted :class:`~methods.SPDDMP`,
in whitened coordinates (:class:`DMPParameters`): one exploration scale fits
every weight. A perturbed parameter vector is a perturbed DMP, whose
reproduction is SPD by construction (the Exp map integrates it); a bounded
output map keeps every eigenvalue inside the environment's bounds, so that no
action is ever projected. A population of perturbed DMPs is reproduced in one
batched call (:meth:`DMPParameters.rollout`).

Two searches share one interface, ``search(evaluate, theta0, ...)`` with
``evaluate(thetas) -> returns`` (larger is better):

- :func:`pibb`: PI^BB (Stulp & Sigaud 2012), the black-box form of PI^2 and
  PoWER's reward-weighted averaging: Gaussian perturbations, weights
  :math:`P_k \\propto \\exp(h\\, (R_k - \\min R) / (\\max R - \\min R))`, the
  mean moved to :math:`\\sum_k P_k \\theta_k`, and an exploration scale that
  decays.
- :func:`cma_search`: CMA-ES (Hansen) through the optional ``cma`` package
  (extra ``cma``).

:func:`evaluate_profiles` runs a batch of stiffness profiles open-loop in the
natively vectorized environment (same episode seeds for every member).
"""

from __future__ import annotations

import copy
import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from methods.dmp import numerics as nx
from methods.dmp.spd_dmp import SPDDMP
from spd_envs._extras import install_hint
from spd_envs._validation import positive_float, positive_int, real_array
from spd_envs.geometry import spd2
from spd_envs.manifold import congruence_matrix
from spd_envs.mass_spring_damper.vector_env import MassSpringDamperVectorEnv

__all__ = [
    "DMPParameters",
    "SearchResult",
    "pibb",
    "cma_search",
    "evaluate_profiles",
    "soft_clip",
]

Evaluate = Callable[[NDArray[np.float64]], NDArray[np.float64]]


def soft_clip(u: NDArray[np.float64], low: float, high: float, width: float) -> NDArray[np.float64]:
    """Smooth, increasing map of the real line onto ``(low, high)``, the identity inside.

    .. math:: \\sigma(u) = a + w\\, \\mathrm{sp}\\Big(\\frac{u - a}{w}\\Big)
              - w\\, \\mathrm{sp}\\Big(\\frac{u - b}{w}\\Big),\\qquad
              \\mathrm{sp}(x) = \\log(1 + e^x),

    with ``a = low``, ``b = high``, ``w = width``: it differs from ``u`` by at
    most :math:`w e^{-(u - a)/w}` (:math:`w e^{-(b - u)/w}`) at a distance from
    the bounds, and its slope is
    :math:`\\mathrm{sig}((u - a)/w) - \\mathrm{sig}((u - b)/w) > 0`.
    """
    a, b, w = low, high, width
    return a + w * np.logaddexp(0.0, (u - a) / w) - w * np.logaddexp(0.0, (u - b) / w)


class DMPParameters:
    """A fitted SPD-DMP as a parameter vector, and batched reproduction of perturbed copies.

    The parameters are the forcing-term weights :math:`W_i` (base-frame, i.e.
    whitened Mandel coordinates of the tangent space at the base), scaled so
    that a unit change of :math:`\\theta_i` shifts the reproduced logarithm
    by about one unit where basis ``i`` is active:

    .. math:: \\theta_i = \\frac{c_i}{\\alpha_z \\beta_z} W_i

    (a forcing term held at :math:`F` shifts the equilibrium of
    :math:`\\tau \\dot z = \\alpha_z(\\beta_z \\mathrm{Log} - z) + F` by
    :math:`F / (\\alpha_z \\beta_z)`, and the feature of basis ``i`` is about
    its centre :math:`c_i` where it is active). In the base frame a unit
    shift multiplies the stiffness by ``e`` along an eigen-direction, whatever
    the stiffness, so one exploration scale fits every weight.

    The output is bounded (a parameterization, not a projection): each
    eigenvalue :math:`\\lambda` of the reproduced matrix is mapped to
    :math:`\\exp(\\sigma(\\log \\lambda))` with :func:`soft_clip` between
    ``log(min_stiffness)`` and ``log(max_stiffness)``, which leaves the
    profile unchanged (to within :math:`w e^{-d/w}`, ``d`` the log-distance
    to a bound) away from the bounds.

    Parameters
    ----------
    dmp : SPDDMP
        A fitted 2x2 or larger SPD-DMP; it is not modified.
    t : array_like, shape (T,), optional
        Time grid of the reproduction, ``dmp.t_`` by default.
    bounds : (float, float), optional
        Eigenvalue bounds of the output; unbounded when None.
    width : float
        Width ``w`` of the soft clip, in log units.
    """

    def __init__(
        self,
        dmp: SPDDMP,
        t: ArrayLike | None = None,
        bounds: tuple[float, float] | None = None,
        width: float = 0.05,
    ) -> None:
        if not isinstance(dmp, SPDDMP):
            raise ValueError(f"dmp must be a fitted SPDDMP; found {type(dmp).__name__}")
        dmp._check_fitted()
        self.dmp = dmp
        self.t = dmp.t_.copy() if t is None else np.asarray(t, dtype=np.float64)
        if self.t.ndim != 1 or self.t.size < 2 or np.any(np.diff(self.t) <= 0):
            raise ValueError(
                f"t must be a strictly increasing (T,) grid; found shape {self.t.shape}"
            )
        if bounds is not None:
            low, high = (float(b) for b in bounds)
            if not 0 < low < high or not math.isfinite(high):
                raise ValueError(f"bounds must be 0 < low < high; found {bounds!r}")
            bounds = (low, high)
        if not width > 0:
            raise ValueError(f"width must be > 0; found {width!r}")
        self.bounds = bounds
        self.width = float(width)
        model = dmp._model()
        self._model = model
        _, alpha_z, beta_z, alpha_x, _, _ = model.gains
        self._gains = (alpha_z, beta_z)
        tau = model.tau
        self._s = np.diff(self.t) / tau
        phases = nx.phase(self.t[:-1], tau=tau, alpha_x=alpha_x, t0=self.t[0])
        self._features = nx.forcing_features(phases, model.centers, model.widths)
        self._scale = model.centers[:, None] / (alpha_z * beta_z)
        self.shape = model.frame_weights.shape
        self.size = int(np.prod(self.shape))
        self._m = model.m
        self._y0 = nx.to_frame(model.start, model.inv_root)
        self._goal = nx.to_frame(model.goal, model.inv_root)

    @property
    def theta0(self) -> NDArray[np.float64]:
        """The imitated DMP's parameter vector, shape ``(n_basis * n,)``."""
        return (self._model.frame_weights * self._scale).ravel()

    def frame_weights(self, theta: ArrayLike) -> NDArray[np.float64]:
        """Base-frame weights of one parameter vector or a batch, ``(..., n_basis, n)``."""
        theta = self._check(theta)
        return theta.reshape(theta.shape[:-1] + self.shape) / self._scale

    def to_dmp(self, theta: ArrayLike) -> SPDDMP:
        """A fitted copy of the DMP with the weights of ``theta`` (its ``weights_`` set)."""
        w = self.frame_weights(theta)
        if w.ndim != 2:
            raise ValueError("to_dmp takes one parameter vector, not a batch")
        out = copy.deepcopy(self.dmp)
        if self._model.whiten:
            out.weights_ = w
        else:
            out.weights_ = w @ congruence_matrix(self._model.root).T
        out._restore()
        return out

    def _check(self, theta: ArrayLike) -> NDArray[np.float64]:
        theta = np.asarray(theta, dtype=np.float64)
        if theta.shape[-1:] != (self.size,) or theta.ndim > 2:
            raise ValueError(
                f"theta must have shape ({self.size},) or (K, {self.size}); found {theta.shape}"
            )
        if not np.all(np.isfinite(theta)):
            raise ValueError("theta must be finite")
        return theta

    def rollout(self, thetas: ArrayLike) -> NDArray[np.float64]:
        """Reproduce a population of DMPs in one batched integration.

        Parameters
        ----------
        thetas : array_like, shape (K, P) or (P,)

        Returns
        -------
        ndarray, shape (K, T, m, m) or (T, m, m)
            SPD profiles, eigenvalues inside ``bounds`` when set.
        """
        thetas = self._check(thetas)
        single = thetas.ndim == 1
        batch = thetas[None] if single else thetas
        forcing = np.einsum("tn,knj->ktj", self._features, self.frame_weights(batch))
        if self._m == 2:
            y = self._rollout2(forcing)
        else:
            alpha_z, beta_z = self._gains
            y = np.stack(
                [nx.rollout(self._y0, self._goal[None], f, self._s, alpha_z, beta_z)[0]
                 for f in forcing]
            )
        out = nx.from_frame(y, self._model.root)
        if self.bounds is not None:
            out = self.bound(out)
        return out[0] if single else out

    def _rollout2(self, forcing: NDArray[np.float64]) -> NDArray[np.float64]:
        """The batched 2x2 closed-form rollout of :mod:`methods.dmp.numerics`, one
        forcing term per member of the population (compiled unless
        ``SPD_DMP_KERNEL=python``)."""
        k = forcing.shape[0]
        alpha_z, beta_z = self._gains
        f = np.swapaxes(forcing @ spd2.MANDEL_TO_PAULI.T, 0, 1)  # (T-1, K, 3)
        y0 = np.broadcast_to(spd2.pauli(self._y0), (k, 3))
        goals = np.broadcast_to(spd2.pauli(self._goal), (1, k, 3))
        with np.errstate(over="ignore", invalid="ignore", divide="ignore"):
            y, _ = nx.rollout2_batched_kernel()(y0, goals, f, self._s, alpha_z, beta_z,
                                                np.zeros((k, 3)))
        states = spd2.from_pauli(y)
        if not np.all(np.isfinite(states)):
            raise ValueError(
                "a perturbed DMP diverged (its profile is no longer finite SPD); "
                "use a smaller exploration scale"
            )
        return states

    def bound(self, x: NDArray[np.float64]) -> NDArray[np.float64]:
        """The bounded output map on SPD matrices ``(..., m, m)``."""
        low, high = self.bounds
        w, v = np.linalg.eigh(x)
        if np.any(w <= 0):
            raise ValueError("a reproduced matrix is not positive definite")
        lam = np.exp(soft_clip(np.log(w), math.log(low), math.log(high), self.width))
        # exp(log(high)) may miss the bound by an ulp
        lam = np.clip(lam, low, high)
        out = (v * lam[..., None, :]) @ np.swapaxes(v, -1, -2)
        return 0.5 * (out + np.swapaxes(out, -1, -2))


@dataclass
class SearchResult:
    """Outcome of a policy search.

    Attributes
    ----------
    theta : ndarray
        Final mean (PI^BB) or CMA-ES mean.
    returns : ndarray, shape (iterations,)
        Return of the mean parameters at each iteration (before its update), on
        that iteration's evaluation.
    population_returns : ndarray, shape (iterations, K)
    sigma : ndarray, shape (iterations,)
        Exploration scale at each iteration.
    evaluations : int
        Parameter vectors evaluated (the mean included).
    wall_time : float
        Seconds.
    """

    theta: NDArray[np.float64]
    returns: NDArray[np.float64]
    population_returns: NDArray[np.float64]
    sigma: NDArray[np.float64]
    evaluations: int
    wall_time: float
    info: dict[str, Any] = field(default_factory=dict)


#: Largest memory, in bytes, that a search may allocate for its candidates and returns.
SEARCH_MEMORY_LIMIT = 4 * 2**30


def _check_search(theta0: ArrayLike, sigma: float, population: int, iterations: int) -> Any:
    theta0 = real_array(theta0, "theta0")
    if theta0.ndim != 1:
        raise ValueError(f"theta0 must be a finite vector; found shape {theta0.shape}")
    positive_float(sigma, "sigma")
    population = positive_int(population, "population", minimum=2)
    iterations = positive_int(iterations, "iterations")
    # the candidates of one iteration, the returns of every iteration
    need = 8 * ((population + 1) * theta0.size * 3 + iterations * (population + 2))
    if need > SEARCH_MEMORY_LIMIT:
        raise ValueError(
            f"population = {population} and iterations = {iterations} with {theta0.size} "
            f"parameters would need {need / 2**30:.3g} GiB for the candidates and the "
            f"returns, more than the {SEARCH_MEMORY_LIMIT / 2**30:g} GiB limit "
            "(methods.policy_search.SEARCH_MEMORY_LIMIT); use a smaller population"
        )
    return theta0


def _evaluate(evaluate: Evaluate, thetas: NDArray[np.float64]) -> NDArray[np.float64]:
    returns = real_array(evaluate(thetas), "the returns of evaluate",
                         remedy="evaluate must return finite returns, one per candidate")
    if returns.shape != (len(thetas),):
        raise ValueError(
            f"evaluate must return {len(thetas)} finite returns; found shape {returns.shape}"
        )
    return returns


def pibb(
    evaluate: Evaluate,
    theta0: ArrayLike,
    *,
    sigma: float = 0.3,
    population: int = 10,
    iterations: int = 100,
    h: float = 10.0,
    decay: float = 0.98,
    min_sigma: float = 0.02,
    seed: int | np.random.Generator | None = None,
    callback: Callable[[int, NDArray[np.float64], float], None] | None = None,
) -> SearchResult:
    """PI^BB: reward-weighted averaging of Gaussian perturbations.

    Each iteration evaluates the mean :math:`\\theta` and ``K = population``
    perturbations :math:`\\theta_k = \\theta + \\sigma \\epsilon_k`,
    :math:`\\epsilon_k \\sim \\mathcal N(0, I)`, in one call of ``evaluate``,
    then

    .. math:: P_k = \\frac{e^{h s_k}}{\\sum_j e^{h s_j}},\\quad
              s_k = \\frac{R_k - \\min_j R_j}{\\max_j R_j - \\min_j R_j},\\qquad
              \\theta \\leftarrow \\sum_k P_k \\theta_k,\\quad
              \\sigma \\leftarrow \\max(\\sigma_{min}, \\gamma \\sigma)

    (Stulp & Sigaud, "Path integral policy improvement with covariance
    matrix adaptation", ICML 2012, with the fixed decay of their PI^BB
    experiments; PoWER's update is the same average with returns as weights).

    Parameters
    ----------
    evaluate : callable
        ``evaluate(thetas (K + 1, P)) -> (K + 1,)`` returns, larger better;
        row 0 is the mean.
    theta0 : array_like, shape (P,)
    sigma, population, iterations, h, decay, min_sigma
        As in the update above.
    seed : int or Generator, optional
        Of the perturbations.
    callback : callable, optional
        ``callback(iteration, theta, mean_return)`` after each iteration.
    """
    theta = _check_search(theta0, sigma, population, iterations).copy()
    h = positive_float(h, "h", allow_zero=True)
    decay = positive_float(decay, "decay", maximum=1.0)
    min_sigma = positive_float(min_sigma, "min_sigma", allow_zero=True)
    rng = np.random.default_rng(seed)
    start = time.perf_counter()
    curve, pop_returns, sigmas = [], [], []
    for it in range(int(iterations)):
        eps = rng.standard_normal((int(population), theta.size))
        candidates = np.vstack([theta, theta + sigma * eps])
        returns = _evaluate(evaluate, candidates)
        curve.append(returns[0])
        pop_returns.append(returns[1:])
        sigmas.append(sigma)
        r = returns[1:]
        spread = r.max() - r.min()
        s = (r - r.min()) / spread if spread > 0 else np.zeros_like(r)
        p = np.exp(h * (s - 1.0))
        p /= p.sum()
        theta = p @ candidates[1:]
        sigma = max(min_sigma, decay * sigma)
        if callback is not None:
            callback(it, theta, float(returns[0]))
    return SearchResult(
        theta=theta,
        returns=np.array(curve),
        population_returns=np.array(pop_returns),
        sigma=np.array(sigmas),
        evaluations=int(iterations) * (int(population) + 1),
        wall_time=time.perf_counter() - start,
    )


def cma_search(
    evaluate: Evaluate,
    theta0: ArrayLike,
    *,
    sigma: float = 0.3,
    population: int = 10,
    iterations: int = 100,
    seed: int | None = None,
    callback: Callable[[int, NDArray[np.float64], float], None] | None = None,
) -> SearchResult:
    """CMA-ES on the same parameters (the optional ``cma`` package).

    Each iteration evaluates the current mean and ``population`` samples in
    one ``evaluate`` call (same interface as :func:`pibb`) and tells CMA-ES
    the negated returns of the samples. ``seed`` seeds CMA-ES's sampler (0 is
    mapped to 1, since ``cma`` reads 0 as "unseeded").
    """
    theta = _check_search(theta0, sigma, population, iterations)
    try:
        import cma
    except ImportError as exc:  # pragma: no cover - depends on the environment
        raise ImportError("cma_search needs the cma package: " + install_hint("cma")) from exc
    if seed is None:
        seed = int(np.random.default_rng().integers(1, 2**31 - 1))
    es = cma.CMAEvolutionStrategy(
        theta,
        sigma,
        {"popsize": int(population), "seed": int(seed) or 1, "verbose": -9, "CMA_diagonal": False},
    )
    start = time.perf_counter()
    curve, pop_returns, sigmas = [], [], []
    for it in range(int(iterations)):
        samples = np.array(es.ask())
        candidates = np.vstack([es.mean, samples])
        returns = _evaluate(evaluate, candidates)
        curve.append(returns[0])
        pop_returns.append(returns[1:])
        sigmas.append(float(es.sigma))
        es.tell(list(samples), list(-returns[1:]))
        if callback is not None:
            callback(it, np.array(es.mean), float(returns[0]))
    return SearchResult(
        theta=np.array(es.mean),
        returns=np.array(curve),
        population_returns=np.array(pop_returns),
        sigma=np.array(sigmas),
        evaluations=int(iterations) * (int(population) + 1),
        wall_time=time.perf_counter() - start,
    )


def evaluate_profiles(
    profiles: ArrayLike,
    seeds: Sequence[int],
    env_kwargs: dict[str, Any] | None = None,
) -> dict[str, NDArray[np.float64]]:
    """Run stiffness profiles open-loop, each on the same episodes, in one vector env.

    Parameters
    ----------
    profiles : array_like, shape (K, T, m, m)
        ``T`` >= the horizon; step ``k`` holds ``profiles[:, k]``.
    seeds : sequence of int
        Episode seeds; every profile runs every seed (common random numbers).
    env_kwargs : dict, optional
        Arguments of the environment.

    Returns
    -------
    dict
        ``"return"`` (K,) mean episode return over the seeds,
        ``"returns"`` (K, len(seeds)), ``"energy"`` (K,) mean positive energy
        injected by stiffness changes (J), ``"steps"`` environment steps used.
    """

    profiles = np.asarray(profiles, dtype=np.float64)
    if profiles.ndim != 4:
        raise ValueError(f"profiles must have shape (K, T, m, m); found {profiles.shape}")
    seeds = [int(s) for s in seeds]
    if not seeds:
        raise ValueError("seeds must hold at least one episode seed")
    k, n_seeds = profiles.shape[0], len(seeds)
    env = MassSpringDamperVectorEnv(num_envs=k * n_seeds, **(env_kwargs or {}))
    if profiles.shape[1] < env.horizon:
        raise ValueError(
            f"profiles must hold at least horizon = {env.horizon} steps; found {profiles.shape[1]}"
        )
    env.reset(seed=[s for _ in range(k) for s in seeds])
    total = np.zeros(k * n_seeds)
    energy = np.zeros(k * n_seeds)
    for step in range(env.horizon):
        actions = np.repeat(profiles[:, step], n_seeds, axis=0)
        _, reward, _, _, info = env.step(actions)
        total += reward
        energy += np.maximum(info["energy_injected"], 0.0)
    returns = total.reshape(k, n_seeds)
    return {
        "return": returns.mean(axis=1),
        "returns": returns,
        "energy": energy.reshape(k, n_seeds).mean(axis=1),
        "steps": np.array(k * n_seeds * env.horizon),
    }

