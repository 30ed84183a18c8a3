"""SPD-DMP's compiled 2x2 rollout against the Python and numpy path (the
reference): the paper's demonstration, batches, per-rollout forcing terms, the
online step, divergence, the choice and the fallback without a compiler.

Agreement: one rollout differs from the Python loop by libm's ``hypot`` against
Python's :func:`math.hypot` (a few units in the last place, carried by the
integration; measured below 1e-13 of the largest entry on the paper's
demonstration), so results are tested to ``RTOL`` relative to their largest
entry; the batched form runs the libm functions numpy itself calls here and is
tested to the same tolerance."""

import os
import shutil
import warnings

import numpy as np
import pytest

from methods import SPDDMP
from methods.dmp import compiled_rollout
from methods.dmp import numerics as nx
from spd_envs import Demonstration, native
from spd_envs import manifold as mf
from spd_envs.geometry import spd2
from spd_envs.mass_spring_damper.demos import rotating_stiffness

pytestmark = pytest.mark.skipif(
    os.name != "posix" or not any(shutil.which(c) for c in ("cc", "gcc", "clang")),
    reason="needs a C compiler on a POSIX system",
)

RTOL = 1e-12


def _close(actual, desired, rtol=RTOL):
    """Equal to ``rtol`` relative to the largest entry (entries near zero carry the
    absolute error of the large ones)."""
    desired = np.asarray(desired)
    np.testing.assert_allclose(actual, desired, rtol=rtol, atol=rtol * np.abs(desired).max())


@pytest.fixture(scope="module")
def policy():
    return SPDDMP().fit(rotating_stiffness())


def _both(fn):
    """``fn(kernel)`` for both kernels: (compiled, python), each a result or its error."""
    out = []
    for kernel in ("c", "python"):
        try:
            out.append(fn(kernel))
        except ValueError as exc:
            out.append(exc)
    return out


def test_the_paper_demo_is_reproduced_alike(policy):
    compiled, python = _both(lambda k: policy.reproduce(kernel=k))
    _close(compiled, python)
    assert np.max(np.abs(compiled - python)) < 1e-13 * np.max(np.abs(python))
    for kwargs in ({"tau": 1.7 * policy.tau_}, {"start": policy.goal_, "goal": policy.start_},
                   {"t": np.linspace(0.0, 3.0, 97)}):
        compiled, python = _both(lambda k, kw=kwargs: policy.reproduce(kernel=k, **kw))
        _close(compiled, python)


def test_batches_with_a_goal_switch_are_reproduced_alike(policy):
    goals = mf.random_spd(2, 40, rng=np.random.default_rng(1), cond=5.0, scale=50.0)
    starts = mf.random_spd(2, 40, rng=np.random.default_rng(2), cond=5.0, scale=50.0)
    cases = [{"goal": goals}, {"start": starts}, {"goal": goals[:1]},
             {"goal": goals, "goal_switch": (0.4 * policy.tau_, starts)},
             {"goal_switch": (0.3 * policy.tau_, goals[0])}]
    for kwargs in cases:
        compiled, python = _both(lambda k, kw=kwargs: policy.reproduce(kernel=k, **kw))
        assert compiled.shape == python.shape
        _close(compiled, python)


def test_the_batched_kernel_with_one_forcing_term_per_rollout():
    rng = np.random.default_rng(12)
    y0 = spd2.pauli(mf.random_spd(2, 6, rng=rng, cond=3.0))
    goals = spd2.pauli(mf.random_spd(2, (30, 6), rng=rng, cond=3.0))
    z0 = rng.standard_normal((6, 3))
    s = np.full(30, 0.01)
    lib = compiled_rollout.library("c")
    for forcing in (rng.standard_normal((30, 3)), rng.standard_normal((30, 6, 3)),
                    np.swapaxes(rng.standard_normal((6, 30, 3)), 0, 1)):  # a strided view
        for g in (goals, goals[:1], np.broadcast_to(goals[:1, :1], (1, 6, 3))):
            y, z = compiled_rollout.rollout2_batch(lib, y0, g, forcing, s, 25.0, 6.25, z0)
            ref_y, ref_z = nx._rollout2_batched(y0, g, forcing, s, 25.0, 6.25, z0)
            _close(y, ref_y)
            _close(z, ref_z)


def test_the_scalar_kernel_follows_the_python_loop_through_the_isotropic_branches():
    lib = compiled_rollout.library("c")
    rng = np.random.default_rng(13)
    y0 = spd2.pauli(mf.random_spd(2, rng=rng, cond=30.0, scale=50.0))
    goals = spd2.pauli(mf.random_spd(2, 60, rng=rng, cond=30.0, scale=50.0))
    goals[7, 1:] = 0.0
    forcing = 50.0 * rng.standard_normal((60, 3))
    z0 = rng.standard_normal(3)
    s = np.full(60, 0.01)
    y, z = compiled_rollout.rollout2(lib, spd2.from_pauli(y0), spd2.from_pauli(goals), forcing,
                                     s, 25.0, 6.25, z0)
    states, z_end = nx._rollout2(y0.tolist(), goals.tolist(), forcing.tolist(), s.tolist(),
                                 25.0, 6.25, z0.tolist())
    _close(y, spd2.from_pauli(np.array(states)))
    _close(z, z_end)
    root = mf.random_spd(2, rng=rng, cond=5.0)
    mapped, _ = compiled_rollout.rollout2(lib, spd2.from_pauli(y0), spd2.from_pauli(goals),
                                          forcing, s, 25.0, 6.25, z0, root)
    _close(mapped, nx.from_frame(y, root))
    # everything isotropic (r = 0 in every step): no hypot of a nonzero pair, so equal bits
    iso = compiled_rollout.rollout2(lib, 3.0 * np.eye(2), 5.0 * np.eye(2)[None],
                                    np.ones((20, 3)) * [1.0, 0, 0], np.full(20, 0.01), 25.0,
                                    6.25, np.zeros(3), 2.0 * np.eye(2))
    ref = nx._rollout2([3.0, 0, 0], [[5.0, 0, 0]] * 20, [[1.0, 0, 0]] * 20, [0.01] * 20,
                       25.0, 6.25)
    np.testing.assert_array_equal(iso[0], nx.from_frame(spd2.from_pauli(np.array(ref[0])),
                                                        2.0 * np.eye(2)))
    assert tuple(iso[1]) == ref[1]


def test_a_root_that_is_not_contiguous_is_copied_for_the_whole_call():
    # a Fortran-ordered or strided root is copied; the copy must outlive the C call
    lib = compiled_rollout.library("c")
    rng = np.random.default_rng(3)
    y0 = mf.random_spd(2, rng=rng, cond=10.0)
    goals = mf.random_spd(2, 1, rng=rng, cond=10.0)
    forcing, s = rng.standard_normal((30, 3)), np.full(30, 0.01)
    root = mf.random_spd(2, rng=rng, cond=5.0)
    expected, _ = compiled_rollout.rollout2(lib, y0, goals, forcing, s, 25.0, 6.25,
                                            np.zeros(3), root)
    wide = np.zeros((2, 4))
    wide[:, ::2] = root
    for other in (np.asfortranarray(root), wide[:, ::2]):
        assert not other.flags.c_contiguous
        got, _ = compiled_rollout.rollout2(lib, y0, goals, forcing, s, 25.0, 6.25,
                                           np.zeros(3), other)
        np.testing.assert_array_equal(got, expected)


def test_the_online_step_is_the_same_in_both_kernels(policy):
    profiles = []
    for kernel in ("c", "python"):
        policy.reset(dt=0.01, kernel=kernel)
        rows = [policy.act() for _ in range(60)]
        policy.set_goal(policy.start_)
        rows += [policy.act() for _ in range(60)]
        profiles.append(np.array(rows))
    _close(profiles[0], profiles[1])
    y, z = mf.random_spd(2, 2, rng=np.random.default_rng(3), cond=4.0)
    z, f = np.random.default_rng(4).standard_normal((2, 3))
    steps = [nx.single_step(y, z, 2.0 * y, f, 0.02, 25.0, 6.25, kernel=k) for k in ("c", "python")]
    for a, b in zip(*steps):
        _close(a, b)


def test_divergence_raises_the_same_error_at_the_same_step_sizes():
    t = np.linspace(0.0, 1.0, 20)
    x = mf.geodesic(np.diag([2.0, 1.0]), np.array([[1.0, 0.5], [0.5, 3.0]]), t)
    forcing = np.zeros((19, 3))
    outcomes = {"c": [], "python": []}
    for s in np.linspace(0.02, 0.8, 40):
        for kernel, out in outcomes.items():
            try:
                y, _ = nx.rollout(x[0], x[-1][None], forcing, np.full(19, s), 64.0, 16.0,
                                  kernel=kernel)
                out.append(nx.spd_or_diverged(y))
            except ValueError as exc:
                assert "overflowed" in str(exc)
                out.append(None)
    failed = [a is None for a in outcomes["python"]]
    assert [a is None for a in outcomes["c"]] == failed
    assert any(failed) and not all(failed)  # the scan crosses the stability limit
    for a, b in zip(outcomes["c"], outcomes["python"]):
        if b is not None and np.abs(b).max() < 1e100:
            _close(a, b, rtol=1e-9)
    for kernel in ("c", "python"):  # the batched path
        with pytest.raises(ValueError, match="overflowed"):
            nx.rollout(np.stack([x[0], x[0]]), np.stack([x[-1], x[0]])[None], forcing,
                       np.full(19, 0.5), 64.0, 16.0, kernel=kernel)
        policy = SPDDMP().fit(rotating_stiffness())
        with pytest.warns(nx.StepSizeWarning):
            policy.reset(dt=5.0, kernel=kernel)
        with pytest.raises(ValueError, match="overflowed"):
            for _ in range(50):
                policy.act()


def test_the_choice_by_argument_and_environment_variable(policy, monkeypatch):
    monkeypatch.setenv(compiled_rollout.KERNEL_ENV, "python")
    assert compiled_rollout.library() is None
    assert compiled_rollout.library("auto") is not None
    monkeypatch.setenv(compiled_rollout.KERNEL_ENV, "fortran")
    with pytest.raises(ValueError, match="SPD_DMP_KERNEL must be one of 'auto', 'python', 'c'"):
        policy.reproduce()
    with pytest.raises(ValueError, match="kernel must be one of"):
        policy.reproduce(kernel="numba")
    with pytest.raises(ValueError, match="kernel must be one of"):
        policy.reset(dt=0.01, kernel="numba")
    larger = SPDDMP(n_basis=5).fit(Demonstration(t=np.linspace(0.0, 1.0, 200), X=mf.geodesic(
        np.eye(3), np.diag([1.0, 2.0, 3.0]), np.linspace(0.0, 1.0, 200))))
    with pytest.raises(ValueError, match="kernel must be one of"):  # checked for any size
        larger.reproduce(kernel="numba")
    assert larger.reproduce(kernel="c").shape == (200, 3, 3)  # 3x3 has no compiled loop


def test_without_a_compiler_auto_falls_back_once_and_c_says_why(policy, tmp_path, monkeypatch):
    monkeypatch.setenv(native.CACHE_DIR_ENV, str(tmp_path / "cache"))
    monkeypatch.setenv("CC", "/nonexistent/cc")
    monkeypatch.setattr(native, "_loaded", {})
    monkeypatch.setattr(native, "_warned", set())
    monkeypatch.setattr(compiled_rollout, "_loaded", {})
    reference = policy.reproduce(kernel="python")
    assert compiled_rollout.fallback_reason() is None
    with pytest.warns(UserWarning, match=r"compiled 2x2 rollout is unavailable .*/nonexistent/cc"
                                         r".*SPD_DMP_KERNEL=python"):
        fallback = policy.reproduce()
    np.testing.assert_array_equal(fallback, reference)  # the Python path itself
    assert "/nonexistent/cc" in compiled_rollout.fallback_reason()
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        policy.reproduce(goal=policy.start_)  # the warning came once
        policy.reset(dt=0.01)
        policy.act()
    with pytest.raises(compiled_rollout.CompiledRolloutUnavailable,
                       match=r"kernel='c' was asked for, but .*/nonexistent/cc"):
        policy.reproduce(kernel="c")
    assert not (tmp_path / "cache").exists() or not list((tmp_path / "cache").iterdir())
