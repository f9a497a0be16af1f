"""Names a package re-exports, imported on first use (PEP 562 module ``__getattr__``).

The packages re-export their main names lazily so that importing one layer (``import
flexarm.control`` on an arm's computer) does not import the layers above it, and so
that ``flexarm.control`` and ``flexarm.adapt``, which use each other's modules, have no
import cycle.
"""

from __future__ import annotations

from importlib import import_module

__all__ = ["lazy_exports"]


def lazy_exports(package: str, namespace: dict, exports: dict[str, str]):
    """A module ``__getattr__`` for ``package``: ``exports`` maps each name to the
    submodule (relative to ``package``) defining it; a name is imported once, then kept
    in the package's ``namespace``."""

    def __getattr__(name: str):
        if name not in exports:
            raise AttributeError(f"module {package!r} has no attribute {name!r}")
        value = getattr(import_module(f".{exports[name]}", package), name)
        namespace[name] = value
        return value

    return __getattr__
