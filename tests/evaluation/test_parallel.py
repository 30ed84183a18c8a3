import numpy as np
import pytest

from evaluation.parallel import Trial, check_backend, run_trials, trial_seed_sequence


def draw(ss, scale=1.0):
    return float(np.random.default_rng(ss).normal()) * scale


def _trials():
    return [Trial(f"exp/method-{k}", seed, draw, {"scale": 2.0})
            for k in range(3) for seed in (0, 5)]


def test_seed_sequence_depends_on_name_and_seed_only():
    a = trial_seed_sequence("compare/gmr-4", 0).generate_state(4)
    assert np.array_equal(a, trial_seed_sequence("compare/gmr-4", 0).generate_state(4))
    assert not np.array_equal(a, trial_seed_sequence("compare/gmr-7", 0).generate_state(4))
    assert not np.array_equal(a, trial_seed_sequence("compare/gmr-4", 1).generate_state(4))


def test_results_do_not_depend_on_order_or_jobs():
    trials = _trials()
    sequential = run_trials(trials)
    parallel = run_trials(trials, n_jobs=2)
    reversed_run = run_trials(trials[::-1], n_jobs=2)[::-1]
    alone = run_trials([trials[3]])
    assert sequential == parallel == reversed_run
    assert alone == [sequential[3]]
    assert len(set(sequential)) == len(sequential)


def test_progress_reports_every_trial():
    seen = []
    run_trials(_trials(), progress=lambda done, total: seen.append((done, total)))
    assert seen == [(k, 6) for k in range(7)]


@pytest.mark.parametrize("kwargs, match", [
    ({"n_jobs": 0}, "n_jobs"),
    ({"backend": "threads"}, "backend"),
    ({"scheduler": "tcp://127.0.0.1:1"}, "scheduler"),
])
def test_bad_arguments(kwargs, match):
    with pytest.raises(ValueError, match=match):
        run_trials(_trials(), **kwargs)


def test_duplicate_trials_and_bad_seed():
    t = _trials()
    with pytest.raises(ValueError, match="distinct"):
        run_trials([t[0], t[0]])
    with pytest.raises(ValueError, match="seed"):
        trial_seed_sequence("x", -1)


def test_dask_backend_matches_loky():
    pytest.importorskip("distributed")
    from distributed import LocalCluster

    check_backend("dask")
    trials = _trials()
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=False,
                      dashboard_address="127.0.0.1:0") as cluster:
        on_dask = run_trials(trials, backend="dask", scheduler=cluster.scheduler_address)
    assert on_dask == run_trials(trials, n_jobs=2)


def _closed_port():
    import socket

    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        return sock.getsockname()[1]  # closed again when this returns


@pytest.mark.parametrize("address, match", [
    ("not an address", "is not a Dask scheduler address"),
    ("tcp://127.0.0.1", "is not a Dask scheduler address"),
    ("gopher://127.0.0.1:70", "unknown protocol"),
    ("", "must be a Dask scheduler address"),
])
def test_malformed_scheduler_addresses_are_refused(address, match):
    pytest.importorskip("distributed")
    with pytest.raises(ValueError, match=match):
        check_backend("dask", address)


def test_an_unreachable_scheduler_is_refused_before_any_work():
    pytest.importorskip("distributed")
    address = f"tcp://127.0.0.1:{_closed_port()}"
    with pytest.raises(ValueError, match="cannot reach the Dask scheduler"):
        check_backend("dask", address)


def test_a_listening_scheduler_address_is_accepted():
    pytest.importorskip("distributed")
    import socket

    with socket.socket() as server:
        server.bind(("127.0.0.1", 0))
        server.listen()
        check_backend("dask", f"tcp://127.0.0.1:{server.getsockname()[1]}")
