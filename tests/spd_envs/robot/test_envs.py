"""The Panda contact environments: Gymnasium contract, determinism, bad input and
faults, the package's wrappers, the task metrics telling stiffness choices apart."""

import math

import gymnasium as gym
import numpy as np
import pytest

mujoco = pytest.importorskip("mujoco")

import spd_envs  # noqa: E402,F401
from spd_envs.mass_spring_damper.energy_tank import EnergyTank  # noqa: E402
from spd_envs.robot.peg_in_hole import PandaPegInHoleEnv, hole_frame  # noqa: E402
from spd_envs.robot.surface_slide import PandaSurfaceSlideEnv, surface_frame  # noqa: E402
from spd_envs.wrappers import SpectralAction, TangentAction  # noqa: E402

IDS = ["spd_envs/PandaSurfaceSlide-v0", "spd_envs/PandaPegInHole-v0"]


def _run(env, stiffness, **reset):
    env.reset(**reset)
    while True:
        _, _, terminated, truncated, info = env.step(stiffness)
        if terminated or truncated:
            return info


@pytest.fixture(scope="module")
def slide():
    return PandaSurfaceSlideEnv()


@pytest.mark.parametrize("env_id", IDS)
def test_check_env(env_id):
    from gymnasium.utils.env_checker import check_env

    env = gym.make(env_id)
    check_env(env.unwrapped, skip_render_check=True)
    obs, info = env.reset(seed=1)
    assert env.observation_space.contains(obs)
    assert obs.shape == (30,)


@pytest.mark.parametrize("mode", ["sync", "async"])
def test_make_vec(mode):
    envs = gym.make_vec(IDS[0], num_envs=2, vectorization_mode=mode)
    try:
        obs, _ = envs.reset(seed=[3, 4])
        assert obs.shape == (2, 30)
        action = np.stack([800.0 * np.eye(3), 1200.0 * np.eye(3)])
        obs, reward, terminated, truncated, info = envs.step(action)
        assert obs.shape == (2, 30) and np.all(np.isfinite(obs))
        assert reward.shape == (2,)
        assert not np.any(terminated)
    finally:
        envs.close()


@pytest.mark.parametrize("cls", [PandaSurfaceSlideEnv, PandaPegInHoleEnv])
def test_same_seed_same_trajectory_to_the_bit(cls):
    space = cls().action_space
    space.seed(0)
    actions = [space.sample() for _ in range(4)]
    runs = []
    for _ in range(2):
        env = cls()
        obs, info = env.reset(seed=11)
        trace = [obs]
        for a in actions:
            trace.append(env.step(a)[0])
        runs.append(np.array(trace))
    np.testing.assert_array_equal(runs[0], runs[1])
    env = cls()
    first = env.reset(seed=11)[1]
    assert env.reset(seed=12)[1] != first  # another seed draws other conditions


def test_bad_actions_are_refused_and_nothing_is_stepped(slide):
    slide.reset(seed=0)
    before = slide.data.time
    for bad, match in [
        (np.diag([500.0, -1.0, 500.0]), "positive definite"),
        (np.full((3, 3), np.nan), "finite"),
        (np.eye(3) * (500 + 1j), "complex|real"),
        (np.eye(3) * 1e5, r"eigenvalues in \[50, 3000\]"),
        (np.eye(2) * 500, "shape"),
    ]:
        with pytest.raises(ValueError, match=match):
            slide.step(bad)
    assert slide.data.time == before


def test_an_unstable_simulation_ends_the_episode_with_a_flag_not_a_nan(slide, tmp_path,
                                                                      monkeypatch):
    monkeypatch.chdir(tmp_path)  # MuJoCo writes its warning to MUJOCO_LOG.TXT here
    slide.reset(seed=0)
    slide.step(1000.0 * np.eye(3))
    slide.data.qvel[0] = np.nan
    obs, reward, terminated, truncated, info = slide.step(1000.0 * np.eye(3))
    assert terminated and not truncated
    assert "unstable" in info["fault"]
    assert np.all(np.isfinite(obs)) and math.isfinite(reward)
    assert info["success"] is False
    with pytest.raises(RuntimeError, match="reset"):
        slide.step(1000.0 * np.eye(3))


def test_slide_success_needs_the_surface_aligned_stiffness(slide):
    frame = surface_frame(math.radians(45))
    aligned = frame @ np.diag([2000.0, 2000.0, 300.0]) @ frame.T
    good = _run(slide, aligned, seed=0, options={"offset": 0.01})
    assert good["success"], good
    assert good["in_band_fraction"] == 1.0 and good["tangential_rmse"] < 0.005
    stiff = _run(slide, 2000.0 * np.eye(3), seed=0, options={"offset": 0.01})
    assert not stiff["success"] and stiff["peak_normal_force"] > 20.0
    soft = _run(slide, 300.0 * np.eye(3), seed=0, options={"offset": 0.01})
    assert not soft["success"] and soft["tangential_rmse"] > 0.005


@pytest.fixture(scope="module")
def peg():
    return PandaPegInHoleEnv()


def test_peg_success_needs_the_hole_aligned_stiffness(peg):
    """The measured separation (docs/robot.md): at 9.5 mm the aligned stiffness inserts,
    a stiff isotropic one exceeds the force limit, a soft one stops short (friction)."""
    frame = hole_frame(math.radians(20))
    options = {"misalignment": (0.0095 * math.cos(0.5), 0.0095 * math.sin(0.5))}
    good = _run(peg, frame @ np.diag([300.0, 300.0, 2000.0]) @ frame.T, seed=0,
                options=options)
    assert good["success"], good
    assert good["max_depth"] >= 0.025 and 0.5 < good["time_to_insert"] < 3.0
    assert 0.0 < good["peak_force"] <= 25.0 and good["lateral_error"] < 0.002
    stiff = _run(peg, 2000.0 * np.eye(3), seed=0, options=options)
    assert not stiff["success"] and stiff["peak_force"] > 25.0
    soft = _run(peg, 300.0 * np.eye(3), seed=0, options=options)
    assert not soft["success"] and soft["max_depth"] < 0.025 and soft["peak_force"] < 25.0


def test_hole_has_a_45_degree_chamfer_and_draws_the_annulus(peg):
    """Rays along the hole axis meet the chamfer at depth (x - w) - c, the wall at 0,
    nothing inside; misalignments fall in the 8-10 mm annulus."""
    from spd_envs.robot.peg_in_hole import PEG_RADIUS

    peg.reset(seed=0, options={"tilt": 0.3, "misalignment": (0.0, 0.0)})
    mujoco.mj_forward(peg.model, peg.data)
    frame, entrance = hole_frame(0.3), peg.entrance
    w, c = PEG_RADIUS + peg.clearance, peg.chamfer
    geomid = np.array([-1], dtype=np.int32)
    peg_body = peg.model.geom_bodyid[next(iter(peg._tool))]
    for x, expected in ((w + 0.25 * c, -0.75 * c), (w + 0.5 * c, -0.5 * c),
                        (w + 1.5 * c, 0.0), (0.5 * w, -0.04)):
        for turn in range(4):
            phi = turn * math.pi / 2
            lateral = x * (math.cos(phi) * frame[:, 0] + math.sin(phi) * frame[:, 1])
            origin = entrance + lateral + 0.05 * frame[:, 2]
            dist = mujoco.mj_ray(peg.model, peg.data, origin, -frame[:, 2], None, 1,
                                 peg_body, geomid)
            assert 0.05 - dist == pytest.approx(expected, abs=1e-9), (x, turn)
    radii = []
    for seed in range(40):
        _, info = peg.reset(seed=seed)
        radii.append(math.hypot(*info["misalignment"]))
    assert 0.008 <= min(radii) and max(radii) <= 0.010 and max(radii) - min(radii) > 0.0015


def test_wrappers_work_unchanged(slide):
    for wrapper in (SpectralAction, TangentAction):
        env = wrapper(slide)
        env.reset(seed=0)
        obs, *_ = env.step(env.action_space.sample())
        assert np.all(np.isfinite(obs))
    tank = EnergyTank(slide, capacity=0.05)
    tank.reset(seed=0)
    levels = []
    for k in range(12):
        stiffness = (3000.0 if k % 2 else 100.0) * np.eye(3)
        *_, info = tank.step(stiffness)
        levels.append(info["tank_level"])
        assert info["tank_injected"] <= info["tank_requested"] + 1e-12
        assert 0.0 <= info["tank_level"] <= 0.05
        assert info["tank_refill"] >= 0.0
    assert min(levels) < 0.05


def test_arguments_and_model_errors(tmp_path):
    with pytest.raises(ValueError, match="angle"):
        PandaSurfaceSlideEnv(angle=math.radians(80))
    with pytest.raises(ValueError, match="friction"):
        PandaSurfaceSlideEnv(friction=-1)
    with pytest.raises(ValueError, match="misalignment"):
        PandaPegInHoleEnv(misalignment=0.5)
    with pytest.raises(ValueError, match="misalignment"):
        PandaPegInHoleEnv(misalignment=(0.01, 0.005))
    with pytest.raises(ValueError, match="chamfer"):
        PandaPegInHoleEnv(chamfer=-0.001)
    with pytest.raises(ValueError, match=r"nothere\.xml.*no such file"):
        PandaSurfaceSlideEnv(model_xml=tmp_path / "nothere.xml")
    env = PandaSurfaceSlideEnv()
    with pytest.raises(ValueError, match="unknown keys"):
        env.reset(options={"angel": 0.3})
    with pytest.raises(RuntimeError, match="reset"):
        PandaSurfaceSlideEnv().step(500.0 * np.eye(3))


def test_path_figure_always(slide):
    import matplotlib

    matplotlib.use("Agg")
    slide.reset(seed=0)
    for _ in range(5):
        slide.step(1000.0 * np.eye(3))
    fig = slide.path_figure(every=1)
    assert len(fig.axes[0].patches) == 5


_RENDER = """
import numpy as np
from spd_envs.robot.surface_slide import PandaSurfaceSlideEnv
env = PandaSurfaceSlideEnv(render_mode="rgb_array", width=64, height=48)
env.reset(seed=0)
first = env.render()
again = env.render()
for _ in range(10):
    env.step(1000.0 * np.eye(3))
moved = env.render()
env.close()
assert first.shape == (48, 64, 3) and first.dtype == np.uint8, (first.shape, first.dtype)
assert first.std() > 10.0  # a scene, not a blank frame
assert np.array_equal(first, again)  # the same state draws the same image
assert np.any(first != moved)  # the arm moved 20 cm down and drew elsewhere
print("rendered")
"""


def test_rgb_array_where_an_opengl_backend_exists():
    """MuJoCo picks its OpenGL backend (MUJOCO_GL) when imported: each is tried in a
    fresh interpreter, the user's MUJOCO_GL first, then EGL and OSMesa."""
    import os
    import subprocess
    import sys

    tried = {}
    for backend in dict.fromkeys([os.environ.get("MUJOCO_GL"), "egl", "osmesa"]):
        if not backend:
            continue
        env = {**os.environ, "MUJOCO_GL": backend, "PYOPENGL_PLATFORM": backend}
        done = subprocess.run([sys.executable, "-c", _RENDER], capture_output=True,
                              text=True, env=env, timeout=180)
        if done.returncode == 0 and "rendered" in done.stdout:
            return
        tail = (done.stderr or done.stdout).strip().splitlines()
        tried[backend] = tail[-1] if tail else f"exit status {done.returncode}"
        if "AssertionError" in (done.stderr or ""):
            pytest.fail(f"MUJOCO_GL={backend} rendered a wrong image: {done.stderr}")
    pytest.skip(f"no OpenGL backend for MuJoCo here: {tried}")


def test_env_card_example_runs():
    import doctest

    finder = doctest.DocTestFinder()
    runner = doctest.DocTestRunner()
    for test in finder.find(PandaSurfaceSlideEnv, "PandaSurfaceSlideEnv"):
        runner.run(test)
    assert runner.summarize(verbose=False).failed == 0


def test_benchmark_command_prints_its_figures(capsys):
    from evaluation.bench import robot as bench

    with pytest.raises(SystemExit) as exit_:
        bench.main(["--help"])
    assert exit_.value.code == 0
    assert "usage: python -m evaluation.bench.robot" in capsys.readouterr().out
    out = bench.benchmark_control(repeats=1, policy_steps=1)
    assert 0 < out["mj_step_us"] and 0 < out["env_per_control_step_us"]
    assert "controller alone" in capsys.readouterr().out
