"""``python -m evaluation.bench``: the benchmark study, as ``spd-eval bench``."""

from evaluation.bench.study import main

if __name__ == "__main__":  # importing the module (the API reference does) runs nothing
    raise SystemExit(main())
