"""The compiled control loop: the same trajectories as the Python loop (the
reference), deterministic, its cache and its fallback, faults handled alike."""

import math
import os
import subprocess
import sys
import textwrap

import numpy as np
import pytest

mujoco = pytest.importorskip("mujoco")

from spd_envs import native  # noqa: E402
from spd_envs.robot import compiled_loop  # noqa: E402
from spd_envs.robot.peg_in_hole import PandaPegInHoleEnv, hole_frame  # noqa: E402
from spd_envs.robot.surface_slide import PandaSurfaceSlideEnv, surface_frame  # noqa: E402

# the only quantity summed in another order (numpy's matrix products against a C
# loop): the damper's dissipated energy; measured differences ~1e-15 relative
DISSIPATION_RTOL = 1e-12


def _episode(env, actions, **reset):
    obs, info = env.reset(**reset)
    rows = [(obs, 0.0, False, False, info)]
    for action in actions:
        rows.append(env.step(action))
        if rows[-1][2] or rows[-1][3]:
            break
    return rows


def _assert_same(rows_c, rows_py):
    assert len(rows_c) == len(rows_py)
    for (obs_c, r_c, term_c, trunc_c, info_c), (obs_p, r_p, term_p, trunc_p, info_p) in zip(
        rows_c, rows_py
    ):
        np.testing.assert_array_equal(obs_c, obs_p)
        assert (r_c, term_c, trunc_c) == (r_p, term_p, trunc_p)
        assert info_c.keys() == info_p.keys()
        for key, value in info_c.items():
            if key == "damper_dissipation":
                assert value == pytest.approx(info_p[key], rel=DISSIPATION_RTOL, abs=1e-300)
            elif isinstance(value, float) and math.isnan(value):
                assert math.isnan(info_p[key])
            else:
                assert value == info_p[key], key


@pytest.fixture(scope="module")
def slides():
    return PandaSurfaceSlideEnv(control_loop="c"), PandaSurfaceSlideEnv(control_loop="python")


@pytest.fixture(scope="module")
def pegs():
    return PandaPegInHoleEnv(control_loop="c"), PandaPegInHoleEnv(control_loop="python")


def test_selection_by_argument_and_environment_variable(slides, monkeypatch):
    assert [env.control_loop for env in slides] == ["c", "python"]
    assert slides[0].control_loop_fallback is None
    monkeypatch.setenv(compiled_loop.CONTROL_LOOP_ENV, "python")
    assert PandaSurfaceSlideEnv().control_loop == "python"
    monkeypatch.setenv(compiled_loop.CONTROL_LOOP_ENV, "fast")
    with pytest.raises(ValueError, match="SPD_ENVS_CONTROL_LOOP must be one of"):
        PandaSurfaceSlideEnv()
    with pytest.raises(ValueError, match="control_loop must be one of"):
        PandaSurfaceSlideEnv(control_loop="cython")


def test_slide_episodes_are_the_same_in_both_loops(slides):
    """Whole episodes, the trajectory to the bit: the aligned stiffness (in contact,
    stick-slip) and random stiffnesses switched at every policy step."""
    frame = surface_frame(math.radians(45))
    aligned = frame @ np.diag([2000.0, 2000.0, 300.0]) @ frame.T
    space = slides[0].action_space
    space.seed(5)
    random = [space.sample() for _ in range(75)]
    for actions, reset in (([aligned] * 75, {"seed": 0, "options": {"offset": 0.01}}),
                           (random, {"seed": 3})):
        rows = [_episode(env, actions, **reset) for env in slides]
        _assert_same(*rows)
        assert rows[0][-1][3]  # ran to the time limit
        np.testing.assert_array_equal(slides[0].data.qpos, slides[1].data.qpos)


def test_peg_episodes_are_the_same_in_both_loops(pegs):
    frame = hole_frame(math.radians(20))
    aligned = frame @ np.diag([300.0, 300.0, 2000.0]) @ frame.T
    rows = [_episode(env, [aligned] * 75, seed=2) for env in pegs]
    _assert_same(*rows)
    assert rows[0][-1][4]["max_depth"] > 0.0  # it went into the hole: contact all along


@pytest.mark.parametrize("loop", ["c", "python"])
def test_each_loop_is_deterministic_to_the_bit(loop):
    env = PandaSurfaceSlideEnv(control_loop=loop)
    space = env.action_space
    space.seed(0)
    actions = [space.sample() for _ in range(6)]
    runs = [np.array([row[0] for row in _episode(env, actions, seed=11)]) for _ in range(2)]
    other = PandaSurfaceSlideEnv(control_loop=loop)
    runs.append(np.array([row[0] for row in _episode(other, actions, seed=11)]))
    np.testing.assert_array_equal(runs[0], runs[1])
    np.testing.assert_array_equal(runs[0], runs[2])


def test_faults_are_handled_alike(slides, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)  # MuJoCo writes its warning to MUJOCO_LOG.TXT here
    stiffness = 1000.0 * np.eye(3)
    unstable = []
    for env in slides:
        env.reset(seed=0)
        env.step(stiffness)
        with pytest.raises(ValueError, match="positive definite"):
            env.step(np.diag([500.0, -1.0, 500.0]))  # refused, nothing stepped
        assert env.data.time == pytest.approx(env.policy_dt)
        env.data.qvel[0] = np.nan
        unstable.append([env.step(stiffness)])
        assert unstable[-1][0][2] and "unstable" in unstable[-1][0][4]["fault"]
    _assert_same(*unstable)
    # a huge velocity: MuJoCo resets the state inside the first mj_step2, the loop
    # sees the time go back at the next mj_step1 (inside the compiled block)
    blown = []
    for env in slides:
        env.reset(seed=0)
        env.step(stiffness)
        env.data.qvel[6] = 1e6
        blown.append([env.step(stiffness)])
        assert blown[-1][0][2] and blown[-1][0][4]["time"] == pytest.approx(0.041)
    _assert_same(*blown)
    # C^T Lambda^-1 C not positive definite at a model update, in both loops: the
    # rotational stiffness's factor C zeroed (a singular K_6, as a singular pose
    # would make Lambda^-1)
    singular = []
    for env in slides:
        env.reset(seed=0)
        rows = [env.step(stiffness)]
        env.controller._c[3:, 3:] = 0.0
        rows.append(env.step(stiffness))
        env.controller._coupled = True  # the next stiffness restores the factor
        singular.append(rows)
        assert rows[-1][2] and "singular" in rows[-1][4]["fault"]
        assert env.data.time == pytest.approx(env.policy_dt)  # stopped at mj_step1 of step 41
    _assert_same(*singular)


@pytest.fixture()
def fresh_cache(tmp_path, monkeypatch):
    """An empty cache directory, and no library loaded in this process for it."""
    monkeypatch.setenv(compiled_loop.CACHE_DIR_ENV, str(tmp_path / "cache"))
    monkeypatch.setattr(native, "_loaded", {})
    monkeypatch.setattr(native, "_warned", set())
    return tmp_path / "cache"


def test_builds_once_into_the_cache_and_reuses_it(fresh_cache):
    compiled_loop.load()
    built = sorted(fresh_cache.iterdir())
    names = [p.name for p in built if not p.name.startswith(".compiled_loop.lock")]
    assert len(names) == 1 and names[0].startswith("compiled_loop-"), names
    assert not [p for p in built if p.name.startswith(".build-")]  # no temporary left
    library = fresh_cache / names[0]
    stamp = library.stat().st_mtime_ns
    native._loaded.clear()
    assert PandaSurfaceSlideEnv(control_loop="c").control_loop == "c"
    assert library.stat().st_mtime_ns == stamp  # loaded, not rebuilt


def test_parallel_workers_share_one_build(fresh_cache):
    code = textwrap.dedent("""
        from spd_envs.robot import compiled_loop
        print(compiled_loop.load()._name)
    """)
    workers = [
        subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE,
                         stderr=subprocess.PIPE, text=True, env=os.environ.copy())
        for _ in range(2)
    ]
    outputs = [w.communicate(timeout=120) for w in workers]
    assert all(w.returncode == 0 for w in workers), outputs
    assert len({out for out, _ in outputs}) == 1
    libraries = [p for p in fresh_cache.iterdir() if p.suffix in (".so", ".dylib")]
    assert len(libraries) == 1


def test_without_a_compiler_auto_falls_back_and_c_says_why(fresh_cache, monkeypatch):
    monkeypatch.setenv("CC", "/nonexistent/cc")
    with pytest.warns(UserWarning, match="compiled control loop is unavailable"):
        env = PandaSurfaceSlideEnv()
    assert env.control_loop == "python"
    assert "/nonexistent/cc" in env.control_loop_fallback
    env.reset(seed=0)
    assert np.all(np.isfinite(env.step(900.0 * np.eye(3))[0]))
    with pytest.raises(compiled_loop.CompiledLoopUnavailable,
                       match=r"control_loop='c' was asked for, but .*nonexistent/cc"):
        PandaSurfaceSlideEnv(control_loop="c")
    assert not fresh_cache.exists() or not list(fresh_cache.glob("compiled_loop-*"))


def test_a_compile_failure_names_the_compiler_output(fresh_cache, tmp_path, monkeypatch):
    fake = tmp_path / "broken-cc"
    fake.write_text("#!/bin/sh\necho 'broken-cc: cannot compile today' >&2\nexit 3\n")
    fake.chmod(0o755)
    monkeypatch.setenv("CC", str(fake))
    with pytest.raises(compiled_loop.CompiledLoopUnavailable,
                       match=r"failed \(exit status 3\): broken-cc: cannot compile today"):
        compiled_loop.load()
    with pytest.warns(UserWarning, match="exit status 3"):
        assert PandaSurfaceSlideEnv(control_loop="auto").control_loop == "python"


def test_an_unwritable_cache_says_which_variable_to_set(tmp_path, monkeypatch):
    blocker = tmp_path / "file"
    blocker.write_text("")
    monkeypatch.setenv(compiled_loop.CACHE_DIR_ENV, str(blocker / "cache"))
    monkeypatch.setattr(native, "_loaded", {})
    with pytest.raises(compiled_loop.CompiledLoopUnavailable, match="SPD_ENVS_CACHE_DIR"):
        compiled_loop.load()
