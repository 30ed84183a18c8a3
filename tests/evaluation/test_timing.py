import pytest

from evaluation.timing import time_call


def test_counts_warmup_and_repeats():
    calls = []
    result = time_call(lambda: calls.append(1), repeat=5, warmup=2, number=3)
    assert len(calls) == 2 + 5 * 3
    assert result.repeat == 5 and result.warmup == 2 and result.number == 3
    assert len(result.times) == 5


def test_statistics_are_ordered_and_consistent():
    result = time_call(lambda: sum(range(1000)), repeat=9, warmup=1)
    assert 0 < result.min <= result.q1 <= result.median <= result.q3 <= result.max
    assert result.iqr == pytest.approx(result.q3 - result.q1)
    assert result.min == min(result.times) and result.max == max(result.times)
    d = result.as_dict("fit_")
    assert d["fit_median"] == result.median and "fit_iqr" in d and "fit_times" not in d


@pytest.mark.parametrize("kwargs", [{"repeat": 0}, {"warmup": -1}, {"number": 0},
                                    {"repeat": 1.5}])
def test_bad_counts(kwargs):
    with pytest.raises(ValueError):
        time_call(lambda: None, **kwargs)


def test_not_callable():
    with pytest.raises(ValueError, match="callable"):
        time_call(3)


def test_setup_runs_untimed_before_each_repeat():
    import time

    events = []
    result = time_call(lambda: events.append("call"), repeat=3, warmup=1,
                       setup=lambda: (events.append("setup"), time.sleep(0.02)))
    assert events == ["setup", "call"] * 4
    assert result.max < 0.01  # the sleeping setup is not in the times
    with pytest.raises(ValueError, match="setup must be callable"):
        time_call(lambda: None, setup=3)
