"""Benchmarks, all timed with :func:`evaluation.timing.time_call`.

- ``spd-eval bench`` (``python -m evaluation.bench``): the study
  (:mod:`evaluation.bench.study`): every registered method, scaling, environment, memory
- ``python -m evaluation.bench.geometry``: batched geometry against naive ``eigh`` calls
- ``python -m evaluation.bench.methods``: SPD-DMP and GMR on the paper's demonstration
- ``python -m evaluation.bench.baselines``: the four DMPs (SPD-DMP and the baselines)
- ``python -m evaluation.bench.env``: the environment's step
- ``python -m evaluation.bench.vector_env``: the vectorized environment against sync
- ``python -m evaluation.bench.sds_rm``: SDS-RM at the size of an R-LASA shape
- ``python -m evaluation.bench.runs``: ``spd-eval --quick`` and ``spd-eval`` end to end
- ``python -m evaluation.bench.ppo_threads``: PPO by torch thread count (extra ``rl``)
"""
