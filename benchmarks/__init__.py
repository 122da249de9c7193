"""Benchmarks of lwplan-ompl: guided vs unguided OMPL planners, plus speed scripts.

``lwplan-bench`` (:mod:`benchmarks.cli`) runs a suite through ``ompl.tools.Benchmark``:

* ``lwplan-bench``: the shipped ``quick`` suite (5 tasks, one 64 x 64 map per datagen family),
  into ``bench_out/quick``;
* ``lwplan-bench --suite paper --dataset DIR``: the test split of a ``lwplan-datagen`` dataset,
  50 runs per planner, 4 s per run;
* ``lwplan-bench --maps DIR [--tasks K|FILE]``: any folder of maps.

Modules: :mod:`~benchmarks.tasks` (suites and tasks), :mod:`~benchmarks.optimal`
(near-optimal lengths, oracle bands), :mod:`~benchmarks.harness` (OMPL Benchmark runs),
:mod:`~benchmarks.logdb` (logs -> Planner Arena SQLite), :mod:`~benchmarks.plots`,
:mod:`~benchmarks.summary`, :mod:`~benchmarks.quick_suite` (builds the shipped suite).
"""
