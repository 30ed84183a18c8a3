"""Tests of the geometry benchmark (its output, not its times)."""

import numpy as np

from evaluation.bench import geometry as bench_geometry
from spd_envs import manifold as mf


def test_naive_reference_is_the_log_map():
    base, point = mf.random_spd(3, 4, rng=0), mf.random_spd(3, 4, rng=1)
    np.testing.assert_allclose(
        bench_geometry.naive_log_map(base, point), mf.log_map(base, point), atol=1e-12
    )


def test_prints_one_row_per_size(capsys):
    assert bench_geometry.main(["--pairs", "20", "--repeat", "1"]) == 0
    lines = capsys.readouterr().out.strip().splitlines()
    rows = [line.split() for line in lines[3:]]
    assert [row[0] for row in rows] == ["2", "3", "6"]
    assert all(row[3].endswith("x") and float(row[4]) < 1e-10 for row in rows)
