"""The Policy contract as code: :func:`check_policy` runs every check on one method.

In the spirit of scikit-learn's ``check_estimator`` and Gymnasium's
``check_env``: a method that passes behaves as the experiments, the
environment and :func:`methods.load` expect of any :class:`~methods.Policy`.
The package's test suite runs it over every registered method, so a new method
gets the checks by being registered::

    from methods.testing import check_policy
    check_policy("my-method")              # raises AssertionError naming the check

:func:`policy_checks` gives the checks one by one (for ``pytest.mark.parametrize``).
Each check builds fresh policies from the spec and fits them on small
deterministic demonstrations (the paper's rotating stiffness profile, 2x2), so
the checks are reproducible and take about a second per method.

The checks, in order:

``not_fitted``
    ``reproduce``, ``reset``, ``act`` and ``save`` raise :class:`NotFittedError`.
``fit_one``, ``fit_several``
    ``fit`` returns the policy; ``reproduce()`` has the demonstration's shape,
    finite and SPD (symmetric only for a method whose ``spd_output`` is False),
    on the default grid and on a one-sample grid.
``act_equals_reproduce``
    ``reset(dt)`` then ``act()`` repeated gives ``reproduce`` on the grid
    ``t_0 + dt k`` (to 1e-12 relative), from a new start too where ``reset``
    takes one; ``act`` before ``reset`` is a ``RuntimeError`` naming ``reset``.
``goal_switching``
    With ``supports_goal_switching``: ``reproduce(goal_switch=...)`` equals
    ``reproduce()`` up to the switch and ends nearer the new goal; ``set_goal``
    during ``act`` gives the same profile. Without: both raise
    :class:`GoalSwitchingNotSupported`.
``save_load``
    ``save`` then ``type(policy).load`` and :func:`methods.load` give the same
    class, parameters and profile (and goal-switched profile).
``corrupted_files``
    Every fitted array replaced by strings, complex numbers, a NaN, itself
    times 1e300, zeros, its negative or a truncated copy, or left out: ``load``
    either raises a ``ValueError`` or gives a policy whose ``reproduce`` and
    ``act`` work (finite, SPD). A file that loads and then fails is a defect.
``bad_input``
    Bad demonstrations, grids, ``dt``, starts and goals raise ``ValueError``
    (a goal the method has no use for may raise ``GoalSwitchingNotSupported``).
``hostile_data``
    Demonstrations that start near their goal, copies of one demonstration,
    demonstrations that share their start, starts near or far from the goal,
    far goals and a grid too coarse for the method: every answer is a finite
    SPD profile or a ``ValueError``, never NaN, a non-SPD matrix or another
    exception, and no ``RuntimeWarning`` leaks.
"""

from __future__ import annotations

import inspect
import json
import os
import tempfile
import warnings
from collections.abc import Callable, Iterator
from typing import Any

import numpy as np
from numpy.typing import NDArray

from methods.base import GoalSwitchingNotSupported, NotFittedError, Policy
from spd_envs import Demonstration
from spd_envs.manifold import distance, is_spd
from spd_envs.mass_spring_damper.demos import rotating_stiffness_profile

__all__ = ["check_policy", "contract_demonstrations", "policy_checks"]

Factory = Callable[[], Policy]
#: Samples and period of the contract's demonstrations (2 s).
_N, _DT = 200, 0.01


def contract_demonstrations() -> dict[str, Any]:
    """The demonstrations the checks fit on (deterministic, 2x2).

    Returns
    -------
    dict
        ``one``: the paper's profile from diag(400, 100) rotating by 90 degrees;
        ``several``: three profiles with different eigenvalues and angles;
        ``t``: their times.
    """
    t = _DT * np.arange(_N)
    one = Demonstration(t=t, X=rotating_stiffness_profile(t))
    several = [
        one,
        Demonstration(t=t, X=rotating_stiffness_profile(t, eigenvalues=(300.0, 150.0),
                                                        angle=np.pi / 3)),
        Demonstration(t=t, X=rotating_stiffness_profile(t, eigenvalues=(500.0, 80.0),
                                                        angle=2 * np.pi / 3)),
    ]
    return {"one": one, "several": several, "t": t}


def _factory(spec: str | Policy | Factory) -> tuple[str, Factory]:
    if isinstance(spec, str):
        from methods import registry

        return spec, lambda: registry.make(spec)
    if isinstance(spec, Policy):
        cls, params = type(spec), spec.get_params()
        return cls.__name__, lambda: cls(**params)
    if callable(spec):
        return getattr(spec, "__name__", repr(spec)), spec
    raise TypeError(f"spec must be a method spec, a Policy or a factory; found {spec!r}")


def _takes(method: Callable[..., Any], name: str) -> bool:
    return name in inspect.signature(method).parameters


def _profile(policy: Policy, out: Any, shape: tuple[int, ...], what: str) -> NDArray:
    """Assert that ``out`` is a finite profile of ``shape``, SPD where promised."""
    out = np.asarray(out)
    assert out.shape == shape, f"{what}: shape {out.shape}, expected {shape}"
    assert np.all(np.isfinite(out)), f"{what}: not finite"
    if policy.spd_output:
        assert np.all(is_spd(out)), f"{what}: not SPD (smallest eigenvalue " \
            f"{np.linalg.eigvalsh(out).min():.3g})"
    else:
        np.testing.assert_allclose(out, np.swapaxes(out, -1, -2), rtol=1e-12, atol=0,
                                   err_msg=f"{what}: not symmetric")
    return out


def _rollout(policy: Policy, n: int, dt: float, **kwargs: Any) -> NDArray:
    policy.reset(dt=dt, **kwargs)
    return np.array([policy.act() for _ in range(n)])


def _raises(kind: type[BaseException] | tuple, call: Callable[[], Any], what: str,
            match: str | None = None) -> None:
    try:
        call()
    except kind as exc:
        if match is not None:
            assert match in str(exc), f"{what}: message {str(exc)!r} does not name {match!r}"
        return
    except Exception as exc:  # noqa: BLE001 - the wrong exception type is the finding
        raise AssertionError(f"{what}: raised {type(exc).__name__}: {exc}, expected "
                             f"{getattr(kind, '__name__', kind)}") from None
    raise AssertionError(f"{what}: no error, expected {getattr(kind, '__name__', kind)}")


# ------------------------------------------------------------------ the checks


def check_not_fitted(make: Factory, data: dict[str, Any]) -> None:
    """An unfitted policy refuses to reproduce, reset, act and save."""
    policy = make()
    assert isinstance(policy, Policy), f"the factory returned {type(policy).__name__}"
    assert not policy.is_fitted, "is_fitted is True before fit"
    _raises(NotFittedError, policy.reproduce, "reproduce before fit")
    _raises(NotFittedError, lambda: policy.reset(dt=_DT), "reset before fit")
    _raises(NotFittedError, policy.act, "act before fit")
    with tempfile.TemporaryDirectory() as folder:
        _raises(NotFittedError, lambda: policy.save(os.path.join(folder, "p.npz")),
                "save before fit")


def check_fit_one(make: Factory, data: dict[str, Any]) -> None:
    """One demonstration: a finite SPD profile on the default and a one-sample grid."""
    demo = data["one"]
    policy = make()
    assert policy.fit(demo) is policy, "fit must return the policy"
    assert policy.is_fitted, "is_fitted is False after fit"
    _profile(policy, policy.reproduce(), demo.X.shape, "reproduce()")
    _profile(policy, policy.reproduce(demo.t[:1] + 0.5), (1, 2, 2), "reproduce(t=[0.5])")


def check_fit_several(make: Factory, data: dict[str, Any]) -> None:
    """Several demonstrations: fit and reproduce on the first one's grid."""
    policy = make().fit(data["several"])
    _profile(policy, policy.reproduce(), data["one"].X.shape, "reproduce() after fit(several)")


def check_act_equals_reproduce(make: Factory, data: dict[str, Any]) -> None:
    """``act`` after ``reset(dt)`` gives ``reproduce(t_0 + dt k)``, to 1e-12."""
    demo = data["one"]
    policy = make().fit(demo)
    _raises(RuntimeError, policy.act, "act before reset", match="reset")
    _raises(RuntimeError, lambda: policy.set_goal(demo.X[0]), "set_goal before reset",
            match="reset" if policy.supports_goal_switching else None)
    grid = demo.t[0] + _DT * np.arange(demo.n_samples)
    cases = [({}, {})]
    if _takes(policy.reset, "start") and _takes(policy.reproduce, "start"):
        start = 1.3 * demo.X[0]
        cases.append(({"start": start}, {"start": start}))
    for online_kwargs, offline_kwargs in cases:
        online = _rollout(policy, demo.n_samples, _DT, **online_kwargs)
        offline = policy.reproduce(grid, **offline_kwargs)
        _profile(policy, online, offline.shape, f"act() after reset({online_kwargs or ''})")
        np.testing.assert_allclose(online, offline, rtol=1e-12,
                                   atol=1e-12 * np.abs(offline).max(),
                                   err_msg=f"act() differs from reproduce ({online_kwargs})")


def _rotated(x: NDArray) -> NDArray:
    r = np.array([[0.0, -1.0], [1.0, 0.0]])
    return r.T @ x @ r


def check_goal_switching(make: Factory, data: dict[str, Any]) -> None:
    """A goal switch works as documented, or raises ``GoalSwitchingNotSupported``."""
    demo = data["one"]
    policy = make().fit(demo)
    new_goal = 1.5 * _rotated(demo.X[-1])
    k = demo.n_samples // 2
    if not policy.supports_goal_switching:
        _raises(GoalSwitchingNotSupported,
                lambda: policy.reproduce(goal_switch=(demo.t[k], new_goal)),
                "reproduce(goal_switch=...) without supports_goal_switching")
        policy.reset(dt=_DT)
        _raises(GoalSwitchingNotSupported, lambda: policy.set_goal(new_goal),
                "set_goal without supports_goal_switching")
        return
    plain = policy.reproduce()
    out = policy.reproduce(goal_switch=(demo.t[k], new_goal))
    _profile(policy, out, plain.shape, "reproduce(goal_switch=...)")
    np.testing.assert_allclose(out[:k], plain[:k], rtol=1e-12,
                               err_msg="the profile before the switch changed")
    assert distance(out[-1], new_goal) < distance(out[-1], demo.X[-1]), \
        "the switched profile does not end nearer the new goal"
    late = policy.reproduce(goal_switch=(demo.t[-1] + 100.0, new_goal))
    np.testing.assert_array_equal(late, plain, err_msg="a switch after the grid changed it")
    policy.reset(dt=_DT)
    online = []
    for j in range(demo.n_samples):
        if j == k:
            policy.set_goal(new_goal)
        online.append(policy.act())
    offline = policy.reproduce(demo.t[0] + _DT * np.arange(demo.n_samples),
                               goal_switch=(demo.t[0] + _DT * k, new_goal))
    np.testing.assert_allclose(np.array(online), offline, rtol=1e-12,
                               atol=1e-12 * np.abs(offline).max(),
                               err_msg="set_goal during act differs from goal_switch")


def check_save_load(make: Factory, data: dict[str, Any]) -> None:
    """``save`` then ``load`` gives the same class, parameters and profiles."""
    from methods import load

    demo = data["one"]
    policy = make().fit(data["several"])
    switch = (demo.t[demo.n_samples // 2], 1.5 * _rotated(demo.X[-1]))
    with tempfile.TemporaryDirectory() as folder:
        path = os.path.join(folder, "policy.npz")
        policy.save(path)
        for loaded in (type(policy).load(path), load(path)):
            assert type(loaded) is type(policy), f"loaded a {type(loaded).__name__}"
            # (JSON keeps a tuple as a list)
            assert loaded.get_params() == json.loads(json.dumps(policy.get_params())), \
                "the parameters changed"
            np.testing.assert_array_equal(loaded.reproduce(), policy.reproduce(),
                                          err_msg="the loaded profile differs")
            if policy.supports_goal_switching:
                np.testing.assert_array_equal(loaded.reproduce(goal_switch=switch),
                                              policy.reproduce(goal_switch=switch),
                                              err_msg="the loaded goal switch differs")


def _corruptions(value: NDArray) -> Iterator[tuple[str, NDArray]]:
    yield "strings", value.astype(str)
    if value.dtype.kind not in "biuf":
        return
    yield "complex numbers", value.astype(complex) + 1j
    if value.size and value.dtype.kind != "b":
        with_nan = value.astype(float)
        with_nan.flat[value.size // 2] = np.nan
        yield "a NaN", with_nan
        yield "values times 1e300", value * 1e300
        yield "its negative", -value
    yield "zeros", np.zeros_like(value)
    if value.ndim:
        yield "a truncated copy", value[: max(value.shape[0] - 1, 0)]
        yield "a flattened copy", value.reshape(-1)[:-1]


def check_corrupted_files(make: Factory, data: dict[str, Any]) -> None:
    """Every corrupted file is refused at load, or loads into a working policy."""
    from methods import load

    policy = make().fit(data["several"])
    with tempfile.TemporaryDirectory() as folder:
        good, bad = os.path.join(folder, "good.npz"), os.path.join(folder, "bad.npz")
        policy.save(good)
        with np.load(good) as saved:
            arrays = dict(saved)
        for name in policy._fitted_attributes:
            missing = {key: value for key, value in arrays.items() if key != name}
            np.savez(bad, **missing)
            _raises(ValueError, lambda: load(bad), f"a file without {name}",
                    match=f"missing ['{name}']")
            for what, value in _corruptions(arrays[name]):
                np.savez(bad, **{**arrays, name: value})
                try:
                    loaded = load(bad)
                except ValueError as exc:
                    named = what in ("strings", "complex numbers")
                    assert not named or name in str(exc), \
                        f"the error for {name} as {what} does not name it: {exc}"
                    continue
                except Exception as exc:  # noqa: BLE001 - the wrong type is the finding
                    raise AssertionError(f"load of {name} as {what} raised "
                                         f"{type(exc).__name__}: {exc}") from None
                try:
                    out = loaded.reproduce()
                    _profile(loaded, out, out.shape, "reproduce()")
                    try:
                        online = _rollout(loaded, 3, _DT)
                    except ValueError:
                        # act may refuse a matrix outside the cone, for such a method only
                        if loaded.spd_output:
                            raise
                    else:
                        _profile(loaded, online, (3,) + out.shape[-2:], "act()")
                except Exception as exc:  # noqa: BLE001 - any failure after a load is one
                    raise AssertionError(f"a file with {name} as {what} loads, then "
                                         f"fails: {type(exc).__name__}: {exc}") from None


def check_bad_input(make: Factory, data: dict[str, Any]) -> None:
    """Bad arguments raise ``ValueError`` (or ``GoalSwitchingNotSupported`` for a goal)."""
    demo = data["one"]
    for bad, what in ((None, "None"), ("demo", "a string"), ([], "an empty list"),
                      (demo.X, "an array"), ([demo, 3], "a list holding a number")):
        _raises(ValueError, lambda bad=bad: make().fit(bad), f"fit({what})")
    policy = make().fit(demo)
    for t, what in (([0.0, 0.2, 0.1], "decreasing"), ([0.0, np.nan], "NaN"),
                    (["a", "b"], "strings"), ([[0.0, 1.0]], "2-d"), ([], "empty")):
        _raises(ValueError, lambda t=t: policy.reproduce(t), f"reproduce(t {what})")
    for dt in (-0.01, 0.0, np.nan, "0.01"):
        _raises(ValueError, lambda dt=dt: policy.reset(dt=dt), f"reset(dt={dt!r})")
    matrices = ((np.eye(3), "3x3"), (np.diag([1.0, -2.0]), "indefinite"),
                (np.full((2, 2), np.nan), "NaN"), (np.eye(2) + 1j, "complex"))
    for x, what in matrices:
        if _takes(policy.reproduce, "start"):
            _raises(ValueError, lambda x=x: policy.reproduce(start=x), f"start {what}")
        _raises((ValueError, GoalSwitchingNotSupported), lambda x=x: policy.reproduce(goal=x),
                f"goal {what}")


def _answer(policy: Policy, call: Callable[[], Any], what: str) -> None:
    """Assert that ``call`` gives a finite (SPD) profile or raises a ValueError."""
    with warnings.catch_warnings():
        warnings.simplefilter("error", RuntimeWarning)
        try:
            out = call()
        except (ValueError, GoalSwitchingNotSupported):
            return
        except Exception as exc:  # noqa: BLE001 - any other failure is the finding
            raise AssertionError(f"{what}: raised {type(exc).__name__}: {exc}") from None
    _profile(policy, out, np.shape(out), what)


def _out_and_back(t: NDArray, rel: float) -> Demonstration:
    """From next to the goal diag(400, 100) out to diag(100, 400) and back."""
    bump = np.sin(np.pi * (t - t[0]) / (t[-1] - t[0]))[:, None]
    start, far, goal = np.log([400.0 * (1 + rel), 100.0]), np.log([100.0, 400.0]), \
        np.log([400.0, 100.0])
    first = (t < 0.5 * (t[0] + t[-1]))[:, None]
    logs = np.where(first, start + (far - start) * bump, goal + (far - goal) * bump)
    return Demonstration(t=t, X=np.array([np.diag(np.exp(v)) for v in logs]))


def check_hostile_data(make: Factory, data: dict[str, Any]) -> None:
    """Valid but extreme data and queries: a finite SPD answer or a ValueError."""
    one, t = data["one"], data["t"]
    goal = one.X[-1]
    shared_start = [one] + [
        Demonstration(t=t, X=rotating_stiffness_profile(t, angle=a)) for a in (1.2, 2.0)
    ]
    fits = {
        "copies of one demonstration": [one, one, one],
        "demonstrations sharing their start": shared_start,
        **{f"a demonstration starting {rel:g} from its goal": _out_and_back(t, rel)
           for rel in (1e-2, 1e-5, 1e-10)},
    }
    for what, demos in fits.items():
        policy = make()
        _answer(policy, lambda policy=policy, demos=demos: policy.fit(demos).reproduce(),
                f"fit and reproduce on {what}")
    policy = make().fit(data["several"])
    root = np.sqrt(goal.diagonal())
    queries: dict[str, dict[str, Any]] = {"a coarse grid": {"t": [0.0, 0.5, 1.0, 1.5]}}
    if _takes(policy.reproduce, "start"):
        for scale in (1.0, 1.0 + 1e-9, 1e3, 1e-3):
            queries[f"a start {scale:g} times the goal"] = {"start": scale * goal}
        queries["a start far along one axis"] = {"start": np.diag(root**2 * [1e6, 1e-6])}
    for scale in (1e4, 1e-4):
        queries[f"a goal {scale:g} times the demonstrated one"] = {"goal": scale * goal}
    for what, kwargs in queries.items():
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", UserWarning)  # StepSizeWarning on the coarse grid
            _answer(policy, lambda kwargs=kwargs: policy.reproduce(**kwargs),
                    f"reproduce from {what}")


#: The checks in the order :func:`check_policy` runs them.
CHECKS: dict[str, Callable[[Factory, dict[str, Any]], None]] = {
    "not_fitted": check_not_fitted,
    "fit_one": check_fit_one,
    "fit_several": check_fit_several,
    "act_equals_reproduce": check_act_equals_reproduce,
    "goal_switching": check_goal_switching,
    "save_load": check_save_load,
    "corrupted_files": check_corrupted_files,
    "bad_input": check_bad_input,
    "hostile_data": check_hostile_data,
}


def policy_checks(spec: str | Policy | Factory) -> list[tuple[str, Callable[[], None]]]:
    """The checks of :func:`check_policy` for ``spec``, as ``(name, run)`` pairs.

    Parameters
    ----------
    spec : str, Policy or callable
        A registered method spec (``"gmr-4"``), an unfitted policy (its class
        and parameters are used) or a factory returning unfitted policies.
    """
    label, make = _factory(spec)
    data = contract_demonstrations()

    def bind(name: str, check: Callable[[Factory, dict[str, Any]], None]) -> Callable[[], None]:
        def run() -> None:
            try:
                check(make, data)
            except AssertionError as exc:
                raise AssertionError(f"{label} fails the Policy check {name!r}: {exc}") from None
        return run

    return [(name, bind(name, check)) for name, check in CHECKS.items()]


def check_policy(spec: str | Policy | Factory) -> None:
    """Run every check of the Policy contract (module docstring) on ``spec``.

    Parameters
    ----------
    spec : str, Policy or callable
        As in :func:`policy_checks`.

    Raises
    ------
    AssertionError
        At the first failing check, naming the method, the check and what failed.
    """
    for _, run in policy_checks(spec):
        run()
