"""The experiments, above the master: what is run, how many times, and what is concluded.

- :mod:`~nnpid_cosim.experiments.scenarios`: the paper's four experiments as data, built
  into diagrams (:func:`~nnpid_cosim.experiments.scenarios.build_diagram`) and run
  (:func:`~nnpid_cosim.experiments.scenarios.run_scenario`);
- :mod:`~nnpid_cosim.experiments.tasks`: the tasks beyond the paper (small step,
  point-to-point, sine, payload change);
- :mod:`~nnpid_cosim.experiments.ablations`: the registered variants of the learners;
- :mod:`~nnpid_cosim.experiments.sweep`: the campaign engine (spec, expansion, worker,
  local and Dask engines, store, resume, summary), which ``reproduce`` and ``sweep`` run on;
- :mod:`~nnpid_cosim.experiments.tuning`: equal tuning with Optuna;
- :mod:`~nnpid_cosim.experiments.report`: the outputs of ``reproduce`` (metrics, Table 1,
  comparisons, claims, figures, report).

Nothing is imported here; import the module you need.
"""

__all__: list[str] = []
