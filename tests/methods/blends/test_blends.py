"""What the two blends share: the bounded scale of a demonstration that starts near its goal."""

import numpy as np
import pytest

import methods
from evaluation.experiments.rlasa import dataset as rlasa
from methods.blends.start_conditioned import MAX_EXCURSION, phase_curves, start_radii
from spd_envs import Demonstration
from spd_envs.manifold import distance, is_spd
from spd_envs.mass_spring_damper.demos import rotating_stiffness

BLENDS = ["similarity-blend", "transfer-blend"]
GOAL = np.diag([400.0, 100.0])


def _out_and_back(rel: float, n: int = 200) -> Demonstration:
    """Out to diag(100, 400) and back to the goal diag(400, 100), starting at
    diag(400 (1 + rel), 100): a start next to the goal, a large excursion."""
    t = np.linspace(0.0, 2.0, n)
    bump = np.sin(np.pi * t / t[-1])[:, None]
    start, far = np.log([400 * (1 + rel), 100.0]), np.log([100.0, 400.0])
    goal = np.log(GOAL.diagonal())
    first = (t < 1.0)[:, None]
    logs = np.where(first, start + (far - start) * bump, goal + (far - goal) * bump)
    return Demonstration(t=t, X=np.array([np.diag(np.exp(v)) for v in logs]))


@pytest.mark.parametrize("name", BLENDS)
@pytest.mark.parametrize("rel", [1e-2, 1e-3, 1e-5])
def test_a_demonstration_that_starts_near_its_goal_gives_a_bounded_spd_skill(name, rel):
    # before: eigenvalues of 0 (not SPD) for the similarity blend, 1.7e89 and NaN for
    # the transfer blend, from the start diag(300, 150)
    demo = _out_and_back(rel)
    start = np.diag([300.0, 150.0])
    out = methods.make(name).fit(demo).reproduce(start=start)
    assert np.all(is_spd(out))
    np.testing.assert_allclose(out[0], start, rtol=1e-10)
    np.testing.assert_allclose(out[-1], GOAL, rtol=1e-10)
    excursion = distance(demo.X, GOAL).max()
    assert distance(out, GOAL).max() <= 3 * MAX_EXCURSION * max(distance(start, GOAL), excursion)


@pytest.mark.parametrize("name", BLENDS)
def test_a_query_in_the_direction_of_a_near_goal_demonstration(name):
    # before: eigenvalues from 2.4e-10 to 1.8e14
    demos = [rotating_stiffness(), rotating_stiffness(angle=np.pi / 3, eigenvalues=(300.0, 120.0)),
             _out_and_back(1e-5)]
    out = methods.make(name).fit(demos).reproduce(start=np.diag([600.0, 100.0]))
    eig = np.linalg.eigvalsh(out)
    assert np.all(is_spd(out))
    assert 10.0 < eig.min() and eig.max() < 1e4


def test_start_radii_bound_the_gain_only_beyond_the_excursion_factor():
    for demo, bounded in ((_out_and_back(1e-3), True), (rotating_stiffness(), False)):
        curves = phase_curves(demo, None).curves
        norms = np.linalg.norm(curves, axis=2)
        expected = norms[0].max() / MAX_EXCURSION if bounded else norms[0, 0]
        np.testing.assert_allclose(start_radii(curves), [expected], rtol=1e-12)


def test_the_bound_leaves_the_packaged_r_lasa_demonstrations_alone():
    for shape in rlasa.shapes():
        curves = phase_curves(rlasa.load(shape), None).curves
        np.testing.assert_array_equal(start_radii(curves), np.linalg.norm(curves[:, 0], axis=1))


@pytest.mark.parametrize("name", BLENDS)
def test_a_start_whose_direction_is_round_off_is_refused(name):
    demo = _out_and_back(1e-11)
    with pytest.raises(ValueError, match=r"demos\[0\] starts at the demonstrations' mean goal"):
        methods.make(name).fit(demo)
