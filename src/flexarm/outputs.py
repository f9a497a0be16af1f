"""Output files that are never left behind looking complete: the helpers of the commands.

Used by :mod:`flexarm.cli` and by :mod:`flexarm.analysis.sweep` (``flexarm sweep``),
which is why they live here and not in either: the command line sits on top of the
analysis layer, and the analysis layer must not import it.

- :func:`check_destination` checks, before any work, that a file can be written at a
  path (the folder exists or can be created, and is writable);
- :func:`temporary_beside` makes the temporary file a writer fills before it is renamed
  onto its destination (``os.replace``), so a failed command leaves no half-written file;
- :func:`write_atomic` writes a text file that way;
- :func:`new_file_mode` is the mode a newly created file gets (``0o666 & ~umask``): the
  temporary files are given it, so outputs come out as if created directly (``mkstemp``
  alone would leave them ``0600``);
- :func:`write_error` is the one-line error for a destination that cannot be written.

Every error is a :class:`~flexarm.errors.FlexarmValueError` naming the option (``--plot``),
the path and what went wrong; the CLI prints it as one line.

Depends only on :mod:`flexarm.errors` (base layer: importable from any layer).
"""

from __future__ import annotations

import os
import tempfile
from pathlib import Path

from .errors import FlexarmValueError

__all__ = ["check_destination", "new_file_mode", "temporary_beside", "write_atomic", "write_error"]


def new_file_mode() -> int:
    """``0o666 & ~umask``: the permissions of a file created now by ``open(..., "w")``.

    The umask is read by setting it and setting it back (there is no other portable
    way); the two calls are adjacent, so only a file created by another thread between
    them could get a different mode.
    """
    umask = os.umask(0o022)
    os.umask(umask)
    return 0o666 & ~umask


def _give_new_file_mode(fd: int) -> None:
    try:
        os.fchmod(fd, new_file_mode())
    except (AttributeError, OSError):  # no fchmod (Windows): keep mkstemp's mode
        pass


def write_error(field: str, path, exc: OSError) -> FlexarmValueError:
    """The one-line error for an output ``path`` of option ``field`` that cannot be written.

    Parameters
    ----------
    field
        The option that named the path (``"--plot"``).
    path
        The destination.
    exc
        The ``OSError`` writing it raised.

    Returns
    -------
    FlexarmValueError
        ``"<field>: <path>: cannot write it (<reason>)"``, to be raised by the caller
        (``raise write_error(...) from None``).
    """
    return FlexarmValueError(f"{field}: {path}: cannot write it ({exc.strerror or exc})")


def write_atomic(path: Path, text: str) -> None:
    """Write ``text`` (UTF-8) to ``path`` through a temporary file beside it.

    The folder of ``path`` is created if missing. The temporary file is renamed onto
    ``path`` only once completely written, and removed if writing fails. The file gets
    the mode of a newly created file (:func:`new_file_mode`), whatever the mode of a
    file it replaces.

    Raises
    ------
    FlexarmValueError
        If the folder cannot be created or the temporary file cannot be made; an
        ``OSError`` while writing or renaming propagates (the temporary file is gone).
    """
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    except OSError as exc:
        raise FlexarmValueError(f"{path}: cannot write it ({exc.strerror or exc})") from None
    try:
        _give_new_file_mode(fd)
        with os.fdopen(fd, "w", encoding="utf-8") as handle:
            handle.write(text)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def check_destination(path: Path, field: str) -> Path:
    """Check, before any work, that an output file can be written at ``path``.

    Parameters
    ----------
    path
        The destination of an output file.
    field
        The option that named it (``"--plot"``), for the error message.

    Returns
    -------
    Path
        ``path``, unchanged. Nothing is created: a missing folder is created only when
        the file is written.

    Raises
    ------
    FlexarmValueError
        If ``path`` is an existing folder or other non-regular file, or its nearest
        existing ancestor is not a folder or not writable.
    """
    expected = "expected a file path in a writable folder"
    if path.is_dir() or (path.exists() and not path.is_file()):
        kind = "a folder" if path.is_dir() else "not a regular file"
        raise FlexarmValueError(f"{field}: cannot write {str(path)!r}: it is {kind}; {expected}")
    folder = path.parent
    while not (folder.exists() or folder.is_symlink()) and folder != folder.parent:
        folder = folder.parent  # the nearest ancestor that exists (or a dangling link)
    if folder.is_symlink() and not folder.exists():
        raise FlexarmValueError(f"{field}: cannot write {str(path)!r}: {str(folder)!r} is a "
                                f"broken symbolic link; {expected}")
    if not folder.is_dir():
        raise FlexarmValueError(f"{field}: cannot write {str(path)!r}: {str(folder)!r} is not a "
                                f"folder; {expected}")
    if not os.access(folder, os.W_OK | os.X_OK):
        raise FlexarmValueError(f"{field}: cannot write {str(path)!r}: the folder {str(folder)!r} "
                                f"is not writable; {expected}")
    return path


def temporary_beside(path: Path, field: str) -> Path:
    """An empty temporary file next to ``path``, to be renamed onto it once complete.

    Parameters
    ----------
    path
        The destination; its folder is created if missing.
    field
        The option that named it, for the error message.

    Returns
    -------
    Path
        A hidden file ``.<name>.<random>.tmp<suffix>`` in the folder of ``path`` (the
        suffix is kept so that writers choosing a format by suffix, e.g. matplotlib,
        pick the right one), with the permissions a new file would get (umask applied).
        The caller removes it if writing fails.

    Raises
    ------
    FlexarmValueError
        If the folder cannot be created or the file cannot be made.
    """
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.",
                                   suffix=f".tmp{path.suffix}")
    except OSError as exc:
        raise write_error(field, path, exc) from None
    try:
        _give_new_file_mode(fd)
    finally:
        os.close(fd)
    return Path(tmp)
