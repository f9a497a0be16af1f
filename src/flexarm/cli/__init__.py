"""The ``flexarm`` command line.

    flexarm --version
    flexarm presets
    flexarm reproduce {single-mass,two-mass,all,single-move} [--out DIR] [--seed N] [--seeds N]
    flexarm simulate ARM [--payload Q] [--controller nominal|adaptive] [--seed N]
                         [--adaptation four-phase|single-move]
                         [--noise Q] [--duration Q] [--json FILE] [--plot FILE]
                         [--log FILE.csv|FILE.parquet] [--animate FILE.gif|FILE.mp4]
                         [--fps N] [--speed F]
    flexarm estimate ARM LOG [--estimator METHOD]  (flexarm.names.ESTIMATOR_METHODS)
                         [--start Q] [--release-after Q] [--json FILE] [--plot FILE]
    flexarm design ARM [--json FILE] [--plot FIG]
    flexarm animate ARM LOG --out FILE.gif|FILE.mp4 [--fps N] [--speed F]
    flexarm faults ARM [--controller nominal|adaptive] [--seed N] [--out FILE.csv]
    flexarm sweep ARM --payload 20g:200g:10 [--friction 1,2] [--noise 0.1mrad]
                      [--controller nominal,adaptive] [--seeds N | --samples N]
                      [--out FILE.parquet] [--plot FILE.png] [--scheduler tcp://host:port]
                      [--workers N] [--engine auto|local|dask]
    flexarm compare ARM [ARM ...] --payload 18g:162g:10
                      [--controller nominal,adaptive,zvd,ei,robust,oracle]
                      [--noise 0.1mrad] [--seeds N] [--hold 1s] [--out FILE.parquet]
                      [--summary FILE.csv] [--plot FILE.png] [--workers N]
                      [--engine auto|local|dask]
    flexarm virtual-arm ARM [--port N | --pty] ...     (flexarm.hardware.cli, docs/hardware.md)
    flexarm run ARM --arm udp://HOST:PORT|serial:///dev/ttyX ...

ARM is a preset name (single-mass, two-mass) or the path of an arm file (TOML).

One module per command (:mod:`flexarm.cli.simulate`, ...), each with its
``add_<command>_command(sub)`` and ``cmd_<command>(args)``; :mod:`~flexarm.cli.common`
(parsing, printing) and :mod:`~flexarm.cli.staging` (output files) are what they share.
A command of another package registers itself the same way, with one call in
:func:`_parser` (``flexarm sweep``: :func:`flexarm.analysis.sweep.add_sweep_command`;
``flexarm run``: :func:`flexarm.hardware.cli.add_run_command`).

Quantities take units (``133g``, ``0.5mrad``, ``2 s``). A bare number is refused
(``--payload: '133' has no unit; expected a mass such as '133 g' or '0.133 kg'``; a bare
``0`` is accepted), and so are the ambiguous symbols ``gr`` (pint's grain, not the gram),
``dr`` (dram) and ``ct`` (carat): :mod:`flexarm.units`. (Arm files keep bare numbers as
SI; ``flexarm sweep`` parses its own lists, see :mod:`flexarm.analysis.sweep`.)

Plausibility (``simulate``): a payload below 1/20 or above 20 times the arm's nominal
tip mass (the adaptive estimator's default range, outside which it rejects an estimate)
and a sensor noise above :data:`NOISE_WARNING` (50 mrad) run with a one-line warning; a
noise above :data:`MAX_NOISE` (1 rad) is refused. When the adaptive controller declines
to adapt (the estimate is rejected: out of range, too uncertain, ...), ``simulate``
prints why (``adaptation  declined at ... s: <reason>``). Human-readable output rounds
floats to 6 significant digits; JSON files keep them in full.

Errors print one line on stderr and exit with status 2; Python warnings (e.g. a
``ModelConsistencyWarning`` for an arm file) and the plausibility warnings print one
line each, ``flexarm: warning: ...``. Ctrl-C prints one line saying which files were
written before it (``flexarm: interrupted; nothing written``) and exits with status 130
(``sweep --out`` writes the finished runs, marked partial, and says so itself).

Output files are never left behind looking complete by a command that failed: their
destinations are checked before any work, naming the option (the folder must exist or
be creatable, and be writable: ``--json``, ``--plot``, ``--log``, ``faults --out``,
``reproduce --out``), each file is written to a temporary file beside its destination
and renamed into place with the permissions of a newly created file (the umask
applied), and ``simulate --json X --plot Y --log Z`` (``estimate --json X --plot Y``)
moves them only once all were written. ``reproduce`` into a folder holding outputs of
an earlier ``reproduce`` removes those of its own files it did not rewrite (exactly
:data:`REPRODUCE_OUTPUTS`: ``reproduce single-mass`` after ``reproduce all`` removes
``fig15.png`` … ``fig20.png``), and nothing else. ``flexarm sweep`` limits: see
:func:`flexarm.analysis.sweep.cmd_sweep`. Run logs (``simulate --log``, the LOG of
``flexarm estimate``): :mod:`flexarm.analysis.run_log` and ``docs/run-logs.md``.
"""

from __future__ import annotations

import argparse
import os
import sys
import warnings
from pathlib import Path

from ..errors import FlexarmError
from ..extras import missing_extra
from ..version import __version__
from .common import Parser, UsageError, show_warning
from .design import add_design_command
from .estimate import add_estimate_command
from .faults import add_faults_command
from .plot import add_plot_command
from .animate import add_animate_command
from .presets import add_presets_command
from .reproduce import REPRODUCE_OUTPUTS, add_reproduce_command
from .simulate import MAX_DURATION, MAX_NOISE, NOISE_WARNING, add_simulate_command
from .staging import written_files

__all__ = ["main", "REPRODUCE_OUTPUTS", "MAX_DURATION", "MAX_NOISE", "NOISE_WARNING"]

#: The commands of this package, one module each (``flexarm.cli.<command>``: its
#: ``add_<command>_command(sub)`` and ``cmd_<command>(args)``). ``flexarm sweep`` and
#: ``flexarm compare`` are defined with their modules (flexarm.analysis.sweep, .compare),
#: whose imports (the batch runner: multiprocessing, concurrent.futures, logging) cost
#: ~50 ms: a command line whose command is one of these gets a parser without those two
#: (:func:`_parser`).
_OWN_COMMANDS = frozenset({"presets", "reproduce", "simulate", "plot", "estimate", "design",
                           "faults", "animate"})


def _parser(command: str | None = None) -> argparse.ArgumentParser:
    """The ``flexarm`` parser; without the sweep and compare commands when ``command`` (the
    command line's first word) is one of :data:`_OWN_COMMANDS` — so that ``flexarm
    design`` does not import the batch machinery — and with every command otherwise
    (``--help``, ``--version``, no command, an unknown one: the choices are all listed).

    A command registers itself with one call, ``add_<command>_command(sub)`` on the
    subparsers ``sub`` (it adds its parser and sets ``func`` to its handler)."""
    parser = Parser(prog="flexarm", description="Adaptive control of single-link flexible arms "
                    "(Feliu, Rattan & Brown, CMU-RI-TR-89-15).",
                    epilog="Quantities take their unit (133g, '0.2 lb', 0.5mrad, 1500ms): a bare "
                    "number is refused (except 0), and so are the ambiguous symbols gr (the grain, "
                    "not the gram), dr (dram) and ct (carat); write grain, dram, carat if meant. "
                    "Errors: one line, status 2; Ctrl-C: one line, status 130.")
    parser.add_argument("--version", action="version", version=f"flexarm {__version__}")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=Parser)
    add_presets_command(sub)
    add_reproduce_command(sub)
    add_simulate_command(sub)
    add_estimate_command(sub)
    add_plot_command(sub)
    add_animate_command(sub)
    add_design_command(sub)
    add_faults_command(sub)
    if command not in _OWN_COMMANDS:
        from ..analysis.sweep import add_sweep_command
        add_sweep_command(sub)
        from ..analysis.compare import add_compare_command
        add_compare_command(sub)
        from ..hardware.cli import add_run_command, add_virtual_arm_command
        add_virtual_arm_command(sub)
        add_run_command(sub)
        from ..identify.cli import add_identify_command, add_validate_command
        add_identify_command(sub)
        add_validate_command(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Entry point of the ``flexarm`` command; returns the exit status.

    While the command runs, Python warnings are shown as one line each on stderr
    (``flexarm: warning: <message>``); the warning filters and ``warnings.showwarning``
    are restored when it returns.
    """
    with warnings.catch_warnings():
        warnings.showwarning = show_warning
        return _run(argv)


def _run(argv: list[str] | None) -> int:
    """Parse ``argv``, run the command and turn its errors into one line on stderr."""
    written_files.clear()
    args = None
    sweep_out = None
    try:
        argv = list(sys.argv[1:] if argv is None else argv)
        args = _parser(argv[0] if argv else None).parse_args(argv)
        args.argv = argv
        if args.command == "sweep" and getattr(args, "out", None):
            sweep_out = (Path(args.out), _signature(Path(args.out)))
        return args.func(args)
    except SystemExit as exc:  # --version, --help
        return exc.code if isinstance(exc.code, int) else (0 if exc.code is None else 2)
    except UsageError as exc:
        print(f"flexarm: error: {exc}", file=sys.stderr)
        return 2
    except FlexarmError as exc:
        print(f"flexarm: error: {exc}", file=sys.stderr)
        return 2
    except ImportError as exc:   # an optional dependency (flexarm[analysis]) not installed
        missing = missing_extra(exc)
        if missing is None:
            raise
        print(f"flexarm: error: {missing}", file=sys.stderr)
        return 2
    except BrokenPipeError:  # the reader went away (`flexarm … | head`): stop quietly
        try:  # point stdout at nothing, so that the interpreter's final flush cannot fail
            os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        except (OSError, ValueError):
            pass
        return 141
    except OSError as exc:
        print(f"flexarm: error: {exc.filename or ''}: {exc.strerror or exc}", file=sys.stderr)
        return 2
    except (ValueError, ArithmeticError, MemoryError) as exc:  # numerical failure, e.g. a
        # model so stiff or a payload so small that the numbers break down
        message = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        print(f"flexarm: error: the computation failed ({type(exc).__name__}: {message})",
              file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        line = _interrupted(args, sweep_out)
        if line:
            print(line, file=sys.stderr, flush=True)
        return 130


def _signature(path: Path):
    """What identifies the file at ``path`` now (None if there is none)."""
    try:
        st = path.stat()
    except OSError:
        return None
    return (st.st_ino, st.st_mtime_ns, st.st_size)


def _interrupted(args, sweep_out) -> str | None:
    """The one line for Ctrl-C: which files were written before it (None when
    ``flexarm sweep`` already said it wrote its partial table)."""
    written = [p for p in written_files if p.exists()]
    if sweep_out is not None:
        path, before = sweep_out
        if _signature(path) not in (None, before):  # the sweep wrote its finished runs
            if not getattr(args, "no_progress", False):
                return None  # it said so itself, in one line
            written.append(path)
    if not written:
        return "flexarm: interrupted; nothing written"
    return f"flexarm: interrupted; wrote only {', '.join(str(p) for p in written)}"
