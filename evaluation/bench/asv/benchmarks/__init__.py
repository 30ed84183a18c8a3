"""The asv (airspeed velocity) suite of spd-dmp: ``asv continuous`` compares two revisions.

Run from ``evaluation/bench/asv/`` (docs/conventions.md, "Benchmarks").
"""
