"""Reference implementations kept for the tests and the benchmarks, not for runs (as torchrl keeps its test
utilities apart): nothing in the runtime packages imports this package (``tests/test_layers.py`` ranks it above them).

* :mod:`~isac_cosim.testing.radio_reference` — the plain-loop reference of one short-term slot (MODEL 2–6, 12) that
  ``radio.slot.evaluate_slot`` is checked against.
* :mod:`~isac_cosim.testing.voi_holdout` — the hold-out VoI estimator that MODEL 8's plug-in estimator replaced
  (``scripts/bench_voi.py`` compares them).
* :mod:`~isac_cosim.testing.bench` — the benchmark scripts' harness (common flags, medians over rounds, the JSON file,
  the co-simulation reference timing).
"""
