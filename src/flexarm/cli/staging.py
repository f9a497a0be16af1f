"""The commands' output files: checked before any work, staged beside their destinations,
moved into place together (nothing left behind by a command that failed)."""

from __future__ import annotations

import os
from pathlib import Path

from ..errors import FlexarmValueError
from ..outputs import check_destination, temporary_beside, write_atomic, write_error

__all__ = ["PLOT_FORMATS", "LOG_FORMATS", "written_files", "stage", "commit", "check_outputs",
           "write_text", "save_figure"]


PLOT_FORMATS = (".png", ".pdf", ".svg")
LOG_FORMATS = (".csv", ".parquet")
#: files written by the running command (for the Ctrl-C message)
written_files: list[Path] = []


def stage(path: Path, field: str, write) -> Path:
    """Write an output to a temporary file beside ``path`` with ``write(tmp)``; the caller
    moves it into place (:func:`commit`). Nothing is left behind if writing fails."""
    staged = temporary_beside(path, field)
    try:
        write(staged)
    except BaseException as exc:
        staged.unlink(missing_ok=True)
        if isinstance(exc, OSError):
            raise write_error(field, path, exc) from None
        raise
    return staged


def commit(json_path: Path | None, json_text: str, staged: list[tuple[Path, Path, str]]) -> None:
    """Write the JSON file, then move every ``(temporary, destination, field)`` of
    ``staged`` into place; if any step fails, the outputs already placed are removed and
    no temporary file is left."""
    placed: list[Path] = []
    try:
        if json_path is not None:
            write_atomic(json_path, json_text)
            placed.append(json_path)
        for tmp, destination, field in staged:
            try:
                os.replace(tmp, destination)
            except OSError as exc:
                raise write_error(field, destination, exc) from None
            placed.append(destination)
        written_files.extend(placed)
    except BaseException:
        for path in placed:
            path.unlink(missing_ok=True)
        raise
    finally:
        for tmp, _, _ in staged:
            tmp.unlink(missing_ok=True)  # gone already once moved into place


def check_outputs(args, *, log: bool = False) -> tuple[Path | None, Path | None, Path | None]:
    """``(json, plot, log)`` destinations of a command, checked before any work: a plot
    has an image suffix, a log ``.csv`` or ``.parquet``; each can be written; no two are
    the same file. (A command without ``--plot``, such as ``flexarm run``: ``None``.)"""
    plot = Path(args.plot) if getattr(args, "plot", None) else None
    json_path = Path(args.json) if args.json else None
    log_path = Path(args.log) if log and args.log else None
    if plot is not None and plot.suffix.lower() not in PLOT_FORMATS:
        raise FlexarmValueError(f"--plot: {args.plot!r} has no supported image suffix; expected one of "
                                f"{', '.join(PLOT_FORMATS)}")
    if log_path is not None and log_path.suffix.lower() not in LOG_FORMATS:
        raise FlexarmValueError(f"--log: {args.log!r} has no supported suffix; expected one of "
                                f"{', '.join(LOG_FORMATS)}")
    if json_path is not None:
        check_destination(json_path, "--json")
    if plot is not None:
        check_destination(plot, "--plot")
        if json_path is not None and plot.resolve() == json_path.resolve():
            raise FlexarmValueError(f"--plot: {args.plot!r} is also the --json file; expected two "
                                    "different paths")
    if log_path is not None:
        check_destination(log_path, "--log")
        for other, name in ((json_path, "--json"), (plot, "--plot")):
            if other is not None and log_path.resolve() == other.resolve():
                raise FlexarmValueError(f"--log: {args.log!r} is also the {name} file; expected "
                                        "different paths")
    return json_path, plot, log_path


def write_text(path: Path, text: str, field: str) -> None:
    """:func:`~flexarm.outputs.write_atomic`, an ``OSError`` naming ``field``."""
    try:
        write_atomic(path, text)
    except OSError as exc:
        raise write_error(field, path, exc) from None
    written_files.append(path)


def save_figure(fig, path: Path) -> None:
    """``flexarm.report.figures.save_figure`` (looked up at the call: tests replace it),
    closing the figure whatever happens."""
    import matplotlib.pyplot as plt

    from ..report import figures

    try:
        figures.save_figure(fig, path)
    finally:
        plt.close(fig)
