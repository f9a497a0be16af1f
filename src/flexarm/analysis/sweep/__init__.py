"""Parameter sweeps on Dask: payload × friction × sensor noise × controller × seed.

- :func:`scenario_grid` builds the list of :class:`~flexarm.analysis.batch.Scenario`;
  :func:`random_scenarios` draws them at random (Monte Carlo) over the same ranges;
- :func:`parse_range` reads ``"20g:200g:10"`` (start:stop:count), ``"54g,133g"`` or ``"0.1mrad"``;
- :func:`run_sweep` runs the scenarios in this process while that is faster, then on
  Dask — an embedded ``LocalCluster`` bound to 127.0.0.1 with no dashboard, or an
  existing scheduler — in chunks, each chunk one task that calls
  :func:`~flexarm.analysis.batch.run_scenario` serially, and optionally writes the
  table to Parquet or CSV (:func:`write_sweep`; :func:`read_sweep` reads both);
- :func:`sweep_map_figure` draws heat maps of the tracking error (reads the table only);
- :func:`add_sweep_command` / :func:`cmd_sweep` wire ``flexarm sweep`` into the CLI.

One module per concern: :mod:`~flexarm.analysis.sweep.grid` (scenario lists),
:mod:`~flexarm.analysis.sweep.ranges` (text ranges and counts),
:mod:`~flexarm.analysis.sweep.io` (tables on disk), :mod:`~flexarm.analysis.sweep.engine`
(the runner), :mod:`~flexarm.analysis.sweep.figures` and
:mod:`~flexarm.analysis.sweep.command` (``flexarm sweep``); the names below are theirs.

See ``docs/sweeps.md``.
"""

from .command import MAX_WORKERS_PER_CORE, add_engine_option, add_sweep_command, cmd_sweep
from .engine import (CLUSTER_OVERHEAD_S, ENGINES, LOCAL_PROBE_S, _worth_a_cluster,
                     default_chunk_size, run_sweep)
from .figures import sweep_map_figure, sweep_scatter_figure
from .grid import MAX_SWEEP_RUNS, random_scenarios, scenario_grid
from .io import (CSV_METADATA_PREFIX, PARQUET_METADATA_KEY, PARTIAL_COLUMN, SWEEP_SUFFIXES,
                 csv_sidecar, read_sweep, sweep_files, write_csv, write_parquet, write_sweep)
from .ranges import parse_range

__all__ = ["scenario_grid", "random_scenarios", "sweep_scatter_figure", "parse_range", "run_sweep",
           "default_chunk_size", "read_sweep", "sweep_map_figure", "add_sweep_command", "cmd_sweep",
           "PARQUET_METADATA_KEY", "write_sweep", "write_csv", "write_parquet", "SWEEP_SUFFIXES",
           "ENGINES", "MAX_SWEEP_RUNS", "MAX_WORKERS_PER_CORE", "add_engine_option",
           "CSV_METADATA_PREFIX", "PARTIAL_COLUMN", "csv_sidecar", "sweep_files", "CLUSTER_OVERHEAD_S", "LOCAL_PROBE_S", "_worth_a_cluster"]
