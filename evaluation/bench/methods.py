"""Speed and accuracy of SPD-DMP and the Riemannian GMR on the paper's demonstration.

``python -m evaluation.bench.methods [--repeats N] [--batch B]`` prints, on
:func:`spd_envs.demos.rotating_stiffness` (400 samples of 2x2, dt = 0.01 s)
with the default hyper-parameters:

- SPD-DMP: the median times of fitting, of one reproduction, of a batch of
  ``B`` reproductions and of an online rollout, then its accuracy (targets:
  fit <= 2 ms, reproduction <= 10 ms, 1000 goals <= 2 s, mean Log-Euclidean
  error <= 1e-4, distance to a switched goal at the end <= 1e-3);
- GMR with 1, 4, 7 and 10 states: the mean Log-Euclidean error beside that of
  the published MATLAB code, and the median times of ``fit`` and ``reproduce``.

All times are medians of :func:`evaluation.timing.time_call`.
"""

from __future__ import annotations

import argparse
import os
from collections.abc import Callable, Sequence

import numpy as np

from evaluation.timing import time_call
from methods.dmp import SPDDMP
from methods.dmp import numerics as nx
from methods.gmr import RiemannianGMR
from methods.gmr.riemannian_gmm import e_step, gmr, m_step, tangent_coordinates
from spd_envs import Demonstration
from spd_envs import manifold as mf
from spd_envs.geometry import kernels
from spd_envs.mass_spring_damper.demos import rotating_stiffness

__all__ = ["REFERENCE_ERRORS", "benchmark_dmp", "benchmark_gmr", "main", "paper_literal_error"]

#: Mean Log-Euclidean errors of Jaquier's published MATLAB code (run under GNU
#: Octave) on the rotating stiffness, for 1, 4, 7 and 10 states.
REFERENCE_ERRORS = {1: 0.60, 4: 0.069, 7: 0.025, 10: 0.012}


def _median(fn: Callable[[], object], repeats: int) -> float:
    return time_call(fn, repeat=repeats, warmup=1).median


def paper_literal_error(demo: Demonstration, dmp: SPDDMP) -> float:
    """Mean Log-Euclidean error of a fit with the paper's differences read literally.

    :math:`\\sigma_l = B(\\mathrm{Log}_{X_{l-1}}(X_l)) / \\delta t` assigned to
    sample ``l`` and :math:`\\dot\\sigma` by ``numpy.gradient`` (central
    differences), reproduced with the same integrator and basis as ``dmp``.
    These differences do not match the integrator's (docs/conventions.md,
    "Discretization"); for comparison only.
    """
    n_basis, alpha_z, beta_z, alpha_x, _, reg = dmp._gains()
    t, x = demo.t, demo.X
    tau = t[-1] - t[0]
    root, inv_root = mf.sqrtm(x[0]), mf.invsqrtm(x[0])
    y = nx.to_frame(x, inv_root)
    velocity = kernels.vec(nx.frame_velocities(y)) / np.diff(t)[:, None]
    z = tau * np.vstack([np.zeros((1, velocity.shape[1])), velocity])
    target = tau * np.gradient(z, t, axis=0) - alpha_z * (beta_z * nx.goal_terms(y, y[-1]) - z)
    centers, widths = nx.rbf_basis(n_basis, alpha_x)
    features = nx.forcing_features(nx.phase(t, tau=tau, alpha_x=alpha_x), centers, widths)
    weights = nx.ridge_weights(features, target, reg)
    out, _ = nx.rollout(y[0], y[-1][None], features[:-1] @ weights, np.diff(t) / tau,
                        alpha_z, beta_z)
    return float(mf.log_euclidean(nx.from_frame(out, root), x).mean())


def benchmark_dmp(repeats: int = 21, batch: int = 1000) -> dict[str, float]:
    """Print and return the medians and accuracy figures of SPDDMP.

    Parameters
    ----------
    repeats : int
        Timed repetitions of each operation (the batch runs ``max(3, repeats // 5)``).
    batch : int
        Number of goals of the batched reproduction.

    Returns
    -------
    dict
        Times in seconds (``fit_s``, ``reproduce_s``, ``batch_s``, ``act_s``)
        and errors (Log-Euclidean).
    """
    demo = rotating_stiffness()
    dmp = SPDDMP().fit(demo)
    goals = mf.random_spd(2, batch, rng=0, cond=4.0, scale=100.0)

    def online() -> None:
        dmp.reset(dt=0.01)
        for _ in range(demo.n_samples):
            dmp.act()

    few = max(3, repeats // 5)
    out: dict[str, float] = {
        "fit_s": _median(lambda: SPDDMP().fit(demo), repeats),
        "reproduce_s": _median(dmp.reproduce, repeats),
        "batch_s": _median(lambda: dmp.reproduce(goal=goals), few),
        "act_s": _median(online, few),
    }
    out["error_mean"] = float(mf.log_euclidean(dmp.reproduce(), demo.X).mean())
    whitened = SPDDMP(whiten=True).fit(demo)
    out["error_mean_whitened"] = float(mf.log_euclidean(whitened.reproduce(), demo.X).mean())
    out["error_mean_paper_literal"] = paper_literal_error(demo, dmp)
    r = np.array([[0.0, -1.0], [1.0, 0.0]])
    new_goal = r.T @ dmp.goal_ @ r
    k = demo.n_samples // 2
    switched = dmp.reproduce(goal_switch=(demo.t[k], new_goal))
    out["switch_end_distance"] = float(mf.log_euclidean(switched[-1], new_goal))
    out["switch_max_step_ratio"] = float(
        mf.log_euclidean(switched[1:], switched[:-1]).max()
        / mf.log_euclidean(demo.X[1:], demo.X[:-1]).max()
    )

    print(f"SPDDMP{dmp.get_params()} on rotating_stiffness() (400 samples, 2x2)")
    print(f"medians over {repeats} repeats ({few} for the batch and the rollout)")
    print(f"  fit, 400 samples 2x2             {out['fit_s'] * 1e3:9.3f} ms   (target <= 2 ms)")
    print(f"  reproduce, 400 steps             {out['reproduce_s'] * 1e3:9.3f} ms   "
          "(target <= 10 ms)")
    print(f"  reproduce, {batch} goals x 400 steps {out['batch_s']:9.3f} s    (target <= 2 s)")
    print(f"  reset + 400 act calls            {out['act_s'] * 1e3:9.3f} ms")
    print("accuracy (Log-Euclidean)")
    print(f"  mean error, defaults             {out['error_mean']:.3e}   (target <= 1e-4)")
    print(f"  mean error, whiten=True          {out['error_mean_whitened']:.3e}")
    print(f"  mean error, paper-literal diffs  {out['error_mean_paper_literal']:.3e}")
    print(f"  goal switch: end distance        {out['switch_end_distance']:.3e}   "
          "(target <= 1e-3)")
    print(f"  goal switch: max step / demo's   {out['switch_max_step_ratio']:.2f}")
    return out


def benchmark_gmr(
    states: tuple[int, ...] = (1, 4, 7, 10), repeats: int = 20
) -> list[dict[str, float]]:
    """Fit and reproduce the paper's demonstration; print and return the figures.

    Parameters
    ----------
    states : tuple of int
        Numbers of states to run.
    repeats : int
        Timed repetitions; medians are reported (one warm-up run first).

    Returns
    -------
    list of dict
        Per number of states: ``n_states``, ``error`` (mean Log-Euclidean
        distance), ``reference`` (MATLAB/Octave error), ``fit_ms`` and
        ``reproduce_ms`` (medians), ``n_iter``.
    """
    demo = rotating_stiffness()
    rows = []
    print(
        f"paper demo: {demo.n_samples} samples of {demo.dim}x{demo.dim}, "
        f"medians over {repeats} runs (1-min load average {os.getloadavg()[0]:.2f} "
        f"on {os.cpu_count()} CPUs)"
    )
    print(
        f"{'states':>6} {'LE error':>9} {'MATLAB':>7} {'EM iter':>7} "
        f"{'fit ms':>8} {'reproduce ms':>12}"
    )
    for k in states:
        model = RiemannianGMR(n_states=k).fit(demo)
        error = float(np.mean(mf.log_euclidean(model.reproduce(demo.t), demo.X)))
        fit_ms = 1e3 * _median(lambda: RiemannianGMR(n_states=k).fit(demo), repeats)
        rep_ms = 1e3 * _median(lambda: model.reproduce(demo.t), repeats)
        row = dict(n_states=k, error=error, reference=REFERENCE_ERRORS.get(k, float("nan")),
                   fit_ms=fit_ms, reproduce_ms=rep_ms, n_iter=model.n_iter_)
        rows.append(row)
        print(
            f"{k:>6} {error:>9.4f} {row['reference']:>7.3f} {model.n_iter_:>7d} "
            f"{fit_ms:>8.2f} {rep_ms:>12.2f}"
        )
    params = RiemannianGMR(n_states=states[-1]).fit(demo).params_
    t, X = np.array(demo.t), np.array(demo.X)
    _, resp, _ = e_step(t, X, params)
    u = tangent_coordinates(t, X, params.means_t, params.means_X)

    def one_iteration() -> None:
        new, _, u_new = m_step(t, X, resp, reg=1e-4, previous=(params, u))
        e_step(t, X, new, u_new)

    iter_ms = 1e3 * _median(one_iteration, repeats)
    cov_ms = 1e3 * _median(lambda: gmr(t, params, return_cov=True), repeats)
    print(
        f"{states[-1]} states: one EM iteration {iter_ms:.2f} ms; "
        f"reproduce with conditional covariances {cov_ms:.2f} ms"
    )
    return rows


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``python -m evaluation.bench.methods``."""
    parser = argparse.ArgumentParser(prog="python -m evaluation.bench.methods",
                                     description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=21, help="timed repeats per operation")
    parser.add_argument("--batch", type=int, default=1000, help="goals of the batched run")
    parser.add_argument("--only", choices=("spd-dmp", "gmr"),
                        help="run one of the two methods only")
    args = parser.parse_args(argv)
    if args.only != "gmr":
        benchmark_dmp(repeats=args.repeats, batch=args.batch)
    if args.only != "spd-dmp":
        benchmark_gmr(repeats=args.repeats)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
