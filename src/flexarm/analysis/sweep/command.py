"""``flexarm sweep``: :func:`add_sweep_command` registers it with the command line (one
call, :func:`flexarm.cli._parser`), :func:`cmd_sweep` runs it.

Part of :mod:`flexarm.analysis.sweep` (docs/sweeps.md).
"""

from __future__ import annotations

import math
import os
import time
from pathlib import Path

from ...errors import FlexarmError, FlexarmTypeError, FlexarmValueError
from ...extras import require_analysis
from ...outputs import check_destination, temporary_beside
from ..batch import CONTROLLERS
from .grid import MAX_SWEEP_RUNS, random_scenarios, scenario_grid
from .ranges import _bounded_range, _count
from .io import SWEEP_SUFFIXES, sweep_files
from .engine import ENGINES, run_sweep
from .figures import sweep_map_figure, sweep_scatter_figure

__all__ = ["add_sweep_command", "cmd_sweep", "add_engine_option", "MAX_SWEEP_RUNS", "MAX_WORKERS_PER_CORE"]

MAX_WORKERS_PER_CORE = 4
"""``--workers`` is at most this many times the usable cores
(:func:`~flexarm.analysis.batch.available_cores`): more worker processes than that only
cost memory and start-up time."""


def add_sweep_command(subparsers):
    """Add ``flexarm sweep`` to an ``argparse`` subparsers object; returns its parser.

    Every argument is read as text and checked in :func:`cmd_sweep`, which raises
    :class:`~flexarm.errors.FlexarmValueError` (one line from the CLI) for bad values.
    """
    sweep = subparsers.add_parser(
        "sweep", help="run a grid of payload × friction × noise × controller × seed (Dask)")
    sweep.add_argument("arm", help="preset name (single-mass, two-mass) or arm file (.toml)")
    sweep.add_argument("--payload", required=True,
                       help="tip masses: start:stop:count (20g:200g:10), a list (54g,133g) or one value")
    sweep.add_argument("--friction", default="1",
                       help="Coulomb-friction scales on the actual motor (e.g. 1,2 or 0.5:2:4); default 1")
    sweep.add_argument("--noise", default="0.1mrad",
                       help="mass-angle sensor noise std. dev. (e.g. 0.1mrad or 0:0.5mrad:3); default 0.1mrad")
    sweep.add_argument("--controller", default="nominal,adaptive",
                       help=f"comma list of {', '.join(CONTROLLERS)} (default nominal,adaptive)")
    sweep.add_argument("--seeds", default=None, help="number of noise seeds 0..N-1 (default 1)")
    sweep.add_argument("--samples", default=None,
                       help="instead of the grid: N random points drawn uniformly over the "
                            "--payload, --friction and --noise ranges, each with its own "
                            "noise seed and every --controller")
    sweep.add_argument("--sample-seed", default="0",
                       help="seed of the random points (default 0)")
    sweep.add_argument("--out", help="write the table to this .parquet or .csv file")
    sweep.add_argument("--plot", help="write heat maps of the RMS tip error to this PNG file")
    sweep.add_argument("--scheduler", help="existing Dask scheduler (tcp://host:port); "
                       "default: a local cluster on 127.0.0.1")
    sweep.add_argument("--workers", default="2",
                       help=f"worker processes of the local cluster (default 2, at most "
                            f"{MAX_WORKERS_PER_CORE} × the usable cores)")
    sweep.add_argument("--chunk-size", default=None, help="runs per Dask task (default: automatic)")
    add_engine_option(sweep)
    sweep.add_argument("--no-progress", action="store_true", help="no progress bar on stderr")
    sweep.epilog = (f"At most {MAX_SWEEP_RUNS} runs per sweep (grid size × controllers × "
                    "seeds, or samples × controllers).")
    sweep.set_defaults(func=cmd_sweep)
    return sweep


def add_engine_option(parser) -> None:
    """The ``--engine`` option of ``flexarm sweep`` and ``flexarm compare`` (:data:`ENGINES`)."""
    parser.add_argument("--engine", default="auto", choices=ENGINES,
                        help="auto (default): in this process while that is faster, the rest "
                             "on the Dask cluster; local: all in this process; dask: all on "
                             "the cluster (--scheduler implies dask)")


_PLOT_SUFFIXES = (".png", ".pdf", ".svg")


def cmd_sweep(args) -> int:
    """Handler of ``flexarm sweep`` (``args`` from :func:`add_sweep_command`).

    Every argument is checked before any cluster is started, each error a
    :class:`~flexarm.errors.FlexarmValueError` naming the option, the value and what was
    expected. Limits: ``--workers`` at most :data:`MAX_WORKERS_PER_CORE` × the usable
    cores (checked also with ``--scheduler``, where it is ignored); ``--seeds``,
    ``--samples``, the count of each ``start:stop:count`` range and the total number
    of runs (payloads × friction scales × noise levels × controllers × seeds, or
    samples × controllers) at most :data:`MAX_SWEEP_RUNS`.

    The ``--out`` and ``--plot`` destinations are checked before the sweep (the folder
    must exist or be creatable, and be writable). The figure is written to a temporary
    file beside ``--plot`` and renamed into place; if drawing or writing it fails, the
    table just written to ``--out`` is removed too, so that a failed command leaves no
    output that looks complete. (On Ctrl-C during the sweep, the finished runs are
    written to ``--out`` marked partial, as by :func:`run_sweep`.) Without the analysis
    extra (pandas, pyarrow, Dask) one line says what to install.
    """
    from ...model.presets import load_arm
    from ..batch import available_cores

    require_analysis("flexarm sweep")
    load_arm(args.arm)  # an unknown arm is one error line, not a table of error rows
    payloads = _bounded_range(args.payload, "kg", "--payload", positive=True)
    frictions = _bounded_range(args.friction, "dimensionless", "--friction", non_negative=True)
    noises = _bounded_range(args.noise, "rad", "--noise", non_negative=True)
    controllers = [c.strip() for c in str(args.controller).split(",")]
    for controller in controllers:
        if controller not in CONTROLLERS:
            raise FlexarmValueError(f"--controller: expected a comma list of {', '.join(CONTROLLERS)}, "
                               f"got {args.controller!r}")
    if args.samples is not None and args.seeds is not None:
        raise FlexarmValueError("--samples: random points draw their own noise seeds; "
                           "expected either --samples or --seeds, got both")
    runs_limit = " (the most runs in one sweep)"
    seeds = range(_count(args.seeds if args.seeds is not None else 1, "--seeds",
                         maximum=MAX_SWEEP_RUNS, limit=runs_limit))
    cores = available_cores()
    workers = _count(args.workers, "--workers", maximum=MAX_WORKERS_PER_CORE * cores,
                     limit=f" ({MAX_WORKERS_PER_CORE} × the {cores} usable cores)")
    chunk_size = None if args.chunk_size is None else _count(args.chunk_size, "--chunk-size")
    if args.out is not None and Path(args.out).suffix.lower() not in SWEEP_SUFFIXES:
        raise FlexarmValueError(f"--out: expected a .parquet or .csv path, got {args.out!r}")
    if args.plot is not None and Path(args.plot).suffix.lower() not in _PLOT_SUFFIXES:
        raise FlexarmValueError(f"--plot: expected a {', '.join(_PLOT_SUFFIXES)} path, got {args.plot!r}")
    out = None if args.out is None else check_destination(Path(args.out), "--out")
    for sidecar in [] if out is None else sweep_files(out)[1:]:
        check_destination(sidecar, "--out")  # the CSV's metadata, NAME.csv.json
    plot = None if args.plot is None else check_destination(Path(args.plot), "--plot")
    if args.samples is not None:
        samples = _count(args.samples, "--samples", maximum=MAX_SWEEP_RUNS, limit=runs_limit)
        sample_seed = _count(args.sample_seed, "--sample-seed", minimum=0)
        sizes = {"--samples": samples, "--controller": len(controllers)}
    else:
        sizes = {"--payload": len(payloads), "--friction": len(frictions), "--noise": len(noises),
                 "--controller": len(controllers), "--seeds": len(seeds)}
    total = math.prod(sizes.values())
    if total > MAX_SWEEP_RUNS:
        raise FlexarmValueError(f"{' × '.join(sizes)}: {' × '.join(map(str, sizes.values()))} = {total} "
                           f"runs; expected at most {MAX_SWEEP_RUNS} runs in one sweep (split it "
                           "into several)")
    if args.samples is not None:
        scenarios = random_scenarios(args.arm, controllers, samples=samples, payloads=payloads,
                                     friction_scales=frictions, noises=noises, seed=sample_seed)
    else:
        scenarios = scenario_grid(args.arm, payloads, controllers, frictions, noises, seeds)
    started = time.perf_counter()
    table = run_sweep(scenarios, scheduler=args.scheduler, workers=workers, chunk_size=chunk_size,
                      progress=not args.no_progress, out=args.out, engine=args.engine)
    wall = time.perf_counter() - started
    failed = int(table["error"].notna().sum())
    unstable = int((~table["stable"]).sum()) - failed
    simulated = float(table["duration_s"].sum(skipna=True))
    print(f"{len(table)} runs in {wall:.1f} s: {len(table) - unstable - failed} stable, "
          f"{unstable} unstable, {failed} failed; {simulated:.0f} simulated s "
          f"({simulated / wall:.0f} per wall s, any cluster's start-up included)")
    if out is None:
        columns = ["payload_kg", "friction_scale", "mass_noise_rad", "controller", "seed",
                   "rms_tip_error_rad", "stable"]
        print(table[columns].to_string(index=False))
    if plot is not None:
        _write_sweep_figure(table, plot, scatter=args.samples is not None, table_path=out)
    if out is not None:
        print(f"wrote {args.out}")
    if plot is not None:
        print(f"wrote {args.plot}")
    return 0


def _write_sweep_figure(table, plot: Path, *, scatter: bool, table_path: Path | None) -> None:
    """Draw the figure of ``table`` and write it to ``plot`` (temporary file + rename).

    Parameters
    ----------
    table
        The sweep table.
    plot
        The destination (.png, .pdf or .svg).
    scatter
        :func:`sweep_scatter_figure` (random samples) instead of :func:`sweep_map_figure`.
    table_path
        The ``--out`` file already written for ``table``; removed if the figure fails.

    Raises
    ------
    FlexarmValueError
        If the figure cannot be written (an ``OSError``), naming ``--plot`` and the path;
        other errors propagate. Either way the temporary file and ``table_path`` are gone.
    """
    drawn = None
    try:
        figure = sweep_scatter_figure(table) if scatter else sweep_map_figure(table)
        drawn = temporary_beside(plot, "--plot")
        figure.savefig(drawn, dpi=110)
        os.replace(drawn, plot)
    except BaseException as exc:
        if drawn is not None:
            drawn.unlink(missing_ok=True)
        for written in [] if table_path is None else sweep_files(table_path):
            written.unlink(missing_ok=True)
        removed = (f"; removed {' and '.join(map(str, sweep_files(table_path)))} too, so that no "
                   "output looks complete") if table_path else ""
        if isinstance(exc, OSError):
            raise FlexarmValueError(f"--plot: {plot}: cannot write it ({exc.strerror or exc}){removed}") from None
        if isinstance(exc, FlexarmError) and removed:
            flavour = FlexarmTypeError if isinstance(exc, TypeError) else FlexarmValueError
            raise flavour(f"{exc}{removed}") from None
        raise
