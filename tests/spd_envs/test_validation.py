"""The shared validators of spd_envs._validation, and the hostile inputs they now refuse."""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from evaluation.parallel import trial_seed_sequence
from evaluation.timing import time_call
from spd_envs import forces
from spd_envs._validation import (
    boolean,
    finite_float,
    one_of,
    positive_float,
    positive_int,
    real_array,
)
from spd_envs.mass_spring_damper import MAX_EPISODE_MEMORY, MassSpringDamperEnv

# ------------------------------------------------------------------ the validators


@given(st.floats(allow_nan=True, allow_infinity=True))
def test_positive_float_accepts_exactly_the_finite_positive_floats(x):
    ok = math.isfinite(x) and x > 0
    if ok:
        assert positive_float(x, "gain") == x
    else:
        with pytest.raises(ValueError, match=r"gain must be a finite number > 0; found"):
            positive_float(x, "gain")
    if math.isfinite(x) and x >= 0:
        assert positive_float(x, "gain", allow_zero=True) == x


@given(st.integers(-10, 10), st.integers(-5, 5), st.integers(0, 8))
def test_positive_int_bounds(value, minimum, span):
    maximum = minimum + span
    if minimum <= value <= maximum:
        assert positive_int(np.int64(value), "n", minimum=minimum, maximum=maximum) == value
    else:
        expected = rf"n must be an integer >= {minimum} and <= {maximum}"
        with pytest.raises(ValueError, match=expected):
            positive_int(value, "n", minimum=minimum, maximum=maximum)


@pytest.mark.parametrize("bad", [True, np.True_, 2.0, "3", None, 1j, [3]])
def test_positive_int_refuses_what_is_not_an_integer(bad):
    with pytest.raises(ValueError, match=r"n_states must be an integer >= 1; found .*\(\w+\)"):
        positive_int(bad, "n_states")


@pytest.mark.parametrize("bad", [True, "x", None, 1 + 0j, [1.0], np.array([1.0])])
def test_number_validators_refuse_non_numbers_and_name_the_type(bad):
    with pytest.raises(ValueError, match=r"tol must be a finite number > 0; found .*\("):
        positive_float(bad, "tol")
    with pytest.raises(ValueError, match=r"p must be a finite real number; found"):
        finite_float(bad, "p")


def test_the_remedy_and_maximum_are_in_the_message():
    with pytest.raises(ValueError, match=r"rate must be a finite number > 0 and <= 10; found "
                                         r"11\.0 \(float\); use a slower rate"):
        positive_float(11.0, "rate", maximum=10, remedy="use a slower rate")


@pytest.mark.parametrize("bad, found", [
    (np.array([1 + 2j]), "complex numbers"),
    ([True, False], "booleans"),
    ("abc", "strings"),
    ([[1.0], [1.0, 2.0]], "a ragged"),
    (np.array([None]), "dtype object"),
])
def test_real_array_refuses_complex_bool_str(bad, found):
    expected = f"weights must be an array of real numbers; found {found}"
    with pytest.raises(ValueError, match=expected):
        real_array(bad, "weights")


def test_real_array_copies_and_counts_non_finite_entries():
    src = np.arange(3)
    out = real_array(src, "x")
    assert out.dtype == np.float64 and not np.shares_memory(out, src)
    with pytest.raises(ValueError, match="x must be finite; found 2 NaN or inf entries"):
        real_array([np.nan, 1.0, np.inf], "x")


def test_one_of():
    assert one_of("time", "init", ("time", "kmeans")) == "time"
    with pytest.raises(ValueError, match=r"init must be one of \['time', 'kmeans'\]"):
        one_of("k-means", "init", ("time", "kmeans"))
    with pytest.raises(ValueError, match="flag must be one of"):
        one_of(1, "flag", (True, False))


def test_boolean_takes_only_true_and_false():
    assert boolean(True, "whiten") is True
    assert boolean(np.bool_(False), "whiten") is False
    for bad in (0, 1, "yes", None, np.array([True])):
        with pytest.raises(ValueError, match=r"whiten must be True or False; found "):
            boolean(bad, "whiten")


# ------------------------------------------------------------------ their users


def test_the_environment_refuses_a_horizon_it_cannot_hold():
    with pytest.raises(ValueError, match=r"horizon = 1000000000 steps would need about 178\.8 "
                                         r"GiB .*use horizon <= "):
        gym.make("spd_envs/MassSpringDamper-v0", horizon=10**9)
    largest = MAX_EPISODE_MEMORY // (64 + 64 * 2) - 1
    with pytest.raises(ValueError, match=f"use horizon <= {largest}"):
        MassSpringDamperEnv(horizon=largest + 1)
    for bad in (float("inf"), float("nan"), "400", 2.5, True):
        with pytest.raises(ValueError, match="horizon must be an integer >= 1"):
            MassSpringDamperEnv(horizon=bad)
    assert MassSpringDamperEnv(horizon=400.0).horizon == 400


@pytest.mark.parametrize("options, match", [
    ([1, 2], r"options must be None or a dict .*found list"),
    ("position", r"options must be None or a dict .*found str"),
    ({"position": [1j, 0.0]}, r"options\['position'\] must be an array of real numbers; found "
                              "complex"),
    ({"velocity": ["a", "b"]}, r"options\['velocity'\] must be an array of real numbers"),
    ({"position": [np.nan, 0.0]}, r"options\['position'\] must be finite"),
    ({"position": [0.0]}, r"options\['position'\] must be a finite \(2,\) array"),
])
def test_reset_options_are_checked(options, match):
    env = MassSpringDamperEnv()
    with pytest.raises(ValueError, match=match):
        env.reset(seed=0, options=options)
    obs, _ = env.reset(seed=0, options={"position": [0.01, 0.0]})
    assert obs[0] == 0.01


@pytest.mark.parametrize("profile, match", [
    (forces.SmoothRandomForce(n_components="3"),
     r"n_components must be an integer >= 1; found '3'"),
    (forces.SmoothRandomForce(amplitude="big"),
     r"amplitude must be a finite number > 0; found 'big'"),
    (forces.PulseForce(n_pulses=2.5), r"n_pulses must be an integer >= 1; found 2\.5"),
    (forces.PulseForce(width=-1.0), "width must be a finite number > 0"),
])
def test_force_profiles_use_the_shared_validators(profile, match):
    with pytest.raises(ValueError, match=match):
        profile.validate(2, 10)


def test_evaluation_counts_use_the_shared_validators():
    with pytest.raises(ValueError, match=r"seed must be an integer >= 0; found 'a' \(str\)"):
        trial_seed_sequence("x", "a")
    with pytest.raises(ValueError, match=r"repeat must be an integer >= 1; found 'many'"):
        time_call(lambda: None, repeat="many")


def test_distinct_choices_keeps_order_refuses_repeats_unknowns_and_strings():
    from spd_envs._validation import distinct_choices

    assert distinct_choices(None, ("a", "b"), "x") == ["a", "b"]
    assert distinct_choices(None, ("a", "b"), "x", default=("b",)) == ["b"]
    assert distinct_choices(["b", "a"], ("a", "b"), "x") == ["b", "a"]
    for bad, message in ((["a", "a"], "distinct"), (["c"], "unknown: \\['c'\\]"),
                         ([], "distinct"), ("ab", "not the string")):
        with pytest.raises(ValueError, match=message):
            distinct_choices(bad, ("a", "b"), "x")


def test_real_array_without_copy_or_finiteness_check_is_the_geometry_contract():
    src = np.array([1.0, np.nan, np.inf])
    assert real_array(src, "x", finite=False, copy=False) is src  # float64: returned as is
    ints = np.arange(3)
    out = real_array(ints, "x", finite=False, copy=False)
    assert out.dtype == np.float64 and not np.shares_memory(out, ints)
    with pytest.raises(ValueError, match="x must be an array of real numbers; found booleans"):
        real_array(np.array([True]), "x", finite=False, copy=False)
    with pytest.raises(ValueError, match=r"found complex numbers \(pass x.real"):
        real_array([1j], "x", finite=False, copy=False)
