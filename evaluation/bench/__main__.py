"""``python -m evaluation.bench``: the benchmark study, as ``spd-eval bench``."""

from evaluation.bench.study import main

raise SystemExit(main())
