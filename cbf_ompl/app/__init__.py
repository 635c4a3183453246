"""The application around the planners: registry, runs, benchmarks, figures and the command line.

Everything here drives the library from the outside (it builds setups and
planners through their public API, and nothing below ``cbf_ompl.app``
imports from here except the package's own re-exports):

* :mod:`~cbf_ompl.app.planners`: the planner registry (names, builders, parameters);
* :mod:`~cbf_ompl.app.plan`: one planning run and its record;
* :mod:`~cbf_ompl.app.benchmark`, :mod:`~cbf_ompl.app.bench_runs`,
  :mod:`~cbf_ompl.app.bench_workers`, :mod:`~cbf_ompl.app.bench_instrument`:
  ``ompl.tools.Benchmark`` runs in worker processes and their log properties;
* :mod:`~cbf_ompl.app.metrics`, :mod:`~cbf_ompl.app.verify`: path metrics and
  the independent safety verifier;
* :mod:`~cbf_ompl.app.plotting`, :mod:`~cbf_ompl.app.demo`: figures and the demo;
* :mod:`~cbf_ompl.app.cli` (parser and ``main``), :mod:`~cbf_ompl.app.cli_options`
  (shared options and checks) and :mod:`~cbf_ompl.app.cli_commands` (the
  subcommands): the ``cbf-ompl`` command, the only code that prints.

The package imports none of its modules eagerly, so that ``cbf-ompl --help``
stays fast.
"""

from __future__ import annotations

__all__: list[str] = []
