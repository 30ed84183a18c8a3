"""The Policy contract of methods.testing: every registered method passes it, and it fails
each kind of broken policy with the check that names the defect."""

import numpy as np
import pytest

import methods
from methods import Policy, as_demonstrations
from methods.testing import CHECKS, check_policy, policy_checks
from spd_envs._validation import positive_float
from spd_envs.demonstration import check_times
from spd_envs.manifold import check_spd, expm, logm

CASES = [(spec, name) for spec in methods.available() for name in CHECKS]


@pytest.mark.parametrize("spec, check", CASES, ids=[f"{s}-{c}" for s, c in CASES])
def test_every_registered_method_passes(spec, check):
    dict(policy_checks(spec))[check]()


class LogMean(Policy):
    """The demonstrations' Log-Euclidean mean at every time: a minimal policy that passes."""

    method = "_contract-mean"
    _fitted_attributes = ("mean_", "gain_", "t_")

    def __init__(self, scale: float = 1.0) -> None:
        self.scale = scale

    def fit(self, demos):
        positive_float(self.scale, "scale")
        items = as_demonstrations(demos)
        self.mean_ = self.scale * expm(np.concatenate([logm(d.X) for d in items]).mean(axis=0))
        self.gain_ = 1.0
        self.t_ = items[0].t.copy()
        return self

    def _restore(self):
        if np.ndim(self.mean_) != 2:
            raise ValueError(f"mean_ must be one matrix; found shape {np.shape(self.mean_)}")
        check_spd(self.mean_, "mean_")
        positive_float(self.gain_, "gain_")
        check_times(self.t_, "t_")

    def reproduce(self, t=None, *, goal=None, goal_switch=None):
        self._check_fitted()
        if goal is not None or goal_switch is not None:
            self._refuse_goal_switching("reproduce(goal=...)")
        grid = self.t_ if t is None else check_times(t, "t")
        return np.broadcast_to(self.mean_, (len(grid),) + self.mean_.shape).copy()

    def reset(self, *, dt, goal=None):
        self._check_fitted()
        positive_float(dt, "dt")
        if goal is not None:
            self._refuse_goal_switching("reset(goal=...)")
        self._running = True

    def act(self, observation=None):
        self._check_fitted()
        if not getattr(self, "_running", False):
            raise RuntimeError("call reset(dt=...) before act")
        return self.gain_ * self.mean_


class Unchecked(LogMean):
    method = "_contract-unchecked"

    def reproduce(self, t=None, *, goal=None, goal_switch=None):
        return np.broadcast_to(self.mean_, (len(self.t_ if t is None else t), 2, 2)).copy()


class Drifting(LogMean):
    method = "_contract-drifting"

    def act(self, observation=None):
        return 1.0001 * super().act()


class LaxLoad(LogMean):
    method = "_contract-lax-load"

    def _restore(self):
        pass


class LooseTimes(LogMean):
    method = "_contract-loose-times"

    def reproduce(self, t=None, *, goal=None, goal_switch=None):
        self._check_fitted()
        grid = self.t_ if t is None else np.asarray(t, dtype=float).reshape(-1)
        return np.broadcast_to(self.mean_, (len(grid),) + self.mean_.shape).copy()


class Overflowing(LogMean):
    method = "_contract-overflowing"

    def reproduce(self, t=None, *, start=None, goal=None, goal_switch=None):
        out = super().reproduce(t, goal=goal, goal_switch=goal_switch)
        if start is not None:
            x = check_spd(start, "start")
            if x.shape != (2, 2):
                raise ValueError(f"start must have shape (2, 2); found {x.shape}")
            with np.errstate(over="ignore"):
                out = out * np.trace(x) ** 100
        return out


@pytest.fixture
def registered(isolated_registries):
    for cls in (LogMean, Unchecked, Drifting, LaxLoad, LooseTimes, Overflowing):
        methods.register(cls.method.lstrip("_"), cls)


def test_a_minimal_policy_passes(registered):
    check_policy("contract-mean")
    check_policy(LogMean(scale=2.0))


@pytest.mark.parametrize("cls, check, match", [
    (Unchecked, "not_fitted", "reproduce before fit: raised AttributeError"),
    (Drifting, "act_equals_reproduce", "act() differs from reproduce"),
    (LaxLoad, "corrupted_files", "gain_ as its negative loads, then fails"),
    (LooseTimes, "bad_input", "reproduce(t decreasing): no error"),
    (Overflowing, "hostile_data", "reproduce from a start 1000 times the goal"),
])
def test_each_broken_policy_fails_the_check_of_its_defect(registered, cls, check, match):
    checks = dict(policy_checks(cls.method.lstrip("_")))
    for name, run in checks.items():
        if name == check:
            with pytest.raises(AssertionError, match=match.replace("(", r"\(").replace(")", r"\)")):
                run()
