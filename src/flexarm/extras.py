"""The optional parts of the installation, and the one line that says what to install.

``pip install flexarm`` installs what an arm's computer runs: the model, the design, the
controllers' ``step()`` and the simulator. The analysis stack — pandas (tables), pyarrow
(Parquet) and Dask's distributed scheduler (sweeps on a cluster) — is the extra
``flexarm[analysis]`` (``make`` installs it): ``flexarm sweep`` and ``flexarm compare``
check for it first (:func:`require_analysis`), and any other command that reaches a
table without it stops with the same one line (:func:`missing_extra`).
"""

from __future__ import annotations

import importlib.util

from .errors import FlexarmError

__all__ = ["ANALYSIS_MODULES", "ANALYSIS_INSTALL", "MissingExtraError", "missing_analysis_modules",
           "require_analysis", "missing_extra"]

#: The top-level modules of the ``analysis`` extra.
ANALYSIS_MODULES = ("pandas", "pyarrow", "dask", "distributed")
#: How to install it.
ANALYSIS_INSTALL = "pip install 'flexarm[analysis]'"


class MissingExtraError(FlexarmError):
    """An optional dependency a command needs is not installed."""


def missing_analysis_modules(modules=ANALYSIS_MODULES) -> list[str]:
    """The top-level ``modules`` (default: all of :data:`ANALYSIS_MODULES`) that cannot be
    imported (found without importing them)."""
    missing = []
    for name in modules:
        try:
            found = importlib.util.find_spec(name) is not None
        except (ImportError, ValueError):
            found = False
        if not found:
            missing.append(name)
    return missing


def _text(what: str, missing) -> str:
    return (f"{what} needs the analysis extra ({', '.join(missing)} not installed); "
            f"install it with: {ANALYSIS_INSTALL}")


def require_analysis(what: str, *, modules=ANALYSIS_MODULES) -> None:
    """Raise :class:`MissingExtraError` naming ``what`` (``"flexarm sweep"``) and the
    install command unless every one of ``modules`` of the analysis extra (default: all
    of them; a Parquet file needs only ``("pyarrow",)``) is there."""
    missing = missing_analysis_modules(modules)
    if missing:
        raise MissingExtraError(_text(what, missing))


def missing_extra(exc: ImportError) -> MissingExtraError | None:
    """The :class:`MissingExtraError` for an ``ImportError`` of a module of the analysis
    extra, or ``None`` for any other import error."""
    name = (getattr(exc, "name", None) or "").split(".")[0]
    if name not in ANALYSIS_MODULES:
        return None
    return MissingExtraError(_text("this command", [name]))
