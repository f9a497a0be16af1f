"""The paper's two laboratory arms, shipped as arm files (``*.toml`` beside this module).

``single-mass.toml`` is section 6.1 in the paper's units; ``two-mass.toml`` is section
6.2, with 54 g masses and ``EI·A``, ``EI·B`` of (29) scaled by ``0.054/0.12136`` to keep
``M⁻¹·EI·A`` exactly as printed (docs/paper-notes.md §5).
"""

from __future__ import annotations

import os
from importlib import resources
from pathlib import Path
from types import MappingProxyType

from ...errors import ModelError, ModelTypeError, describe
from ..arm import Arm, Motor
from ..arm_file import read_arm_file

__all__ = ["PRESETS", "LBF_IN", "load_arm", "paper_motor"]

LBF_IN = 4.4482216152605 * 0.0254  # N·m per lbf·in, exactly (docs/paper-notes.md §5: 0.1129848)

PRESETS = MappingProxyType({"single-mass": "single-mass.toml", "two-mass": "two-mass.toml"})


def paper_motor() -> Motor:
    """The motor identified in section 6.1 (used by both arms)."""
    return load_arm("single-mass").motor


def load_arm(name_or_path: str | os.PathLike) -> Arm:
    """A preset (``"single-mass"``, ``"two-mass"``) or an arm file's path.

    Parameters
    ----------
    name_or_path
        A name of :data:`PRESETS`, or the path of an arm file (a ``.toml`` name, or any
        existing file), read by :func:`~flexarm.model.arm_file.read_arm_file`.

    Raises
    ------
    ModelError
        For an unknown preset or a file that cannot be read or describes an invalid arm
        (:class:`~flexarm.errors.UnitError` for a quantity in it);
        :class:`~flexarm.errors.ModelTypeError` (also a ``TypeError``) when
        ``name_or_path`` is neither a string nor a path.
    """
    if not isinstance(name_or_path, (str, os.PathLike)):
        raise ModelTypeError(
            f"arm: expected a preset name ({', '.join(PRESETS)}) or the path of an arm file "
            f"(.toml), got {describe(name_or_path)}")
    if isinstance(name_or_path, str) and name_or_path in PRESETS:
        with resources.as_file(resources.files(__name__) / PRESETS[name_or_path]) as path:
            return read_arm_file(path)
    path = Path(name_or_path)
    if str(name_or_path).strip() and (path.suffix == ".toml" or path.exists()):
        return read_arm_file(path)
    raise ModelError(
        f"arm: unknown preset {describe(name_or_path)}; expected one of {', '.join(PRESETS)} "
        "or the path of an arm file (.toml)"
    )
