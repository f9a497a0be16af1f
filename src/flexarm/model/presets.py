"""The paper's two laboratory arms, in SI (PAPER-NOTES §5).

1 lbf·in = 0.1129848 N·m. The paper's lumped masses are 54 g; (29) prints them as
0.12136 lb, so the two-mass ``EI·A``, ``EI·B`` are scaled by ``0.054/0.12136`` to keep
``M⁻¹·EI·A`` exactly as printed.
"""

from __future__ import annotations

from types import MappingProxyType

import numpy as np

from ..errors import ModelError, describe
from .arm import Arm, Beam, Maneuver, Motor

__all__ = ["PRESETS", "load_arm", "paper_motor"]

LBF_IN = 0.1129848  # N·m per lbf·in


def paper_motor() -> Motor:
    """The motor identified in section 6.1 (used by both arms)."""
    return Motor(
        inertia=0.005529 * LBF_IN,          # lb·in·s²
        viscous_friction=0.01216 * LBF_IN,  # lb·in/(rad/s)
        torque_constant=2.184 * LBF_IN,     # lb·in/A
        coulomb_friction=0.2883 * LBF_IN,   # lb·in (0.132 A)
        current_limit=3.0,                  # not given in the paper
    )


def _single_mass() -> Arm:
    c = 0.674 * LBF_IN  # (23): Ct = C (θm − θ1)
    ei = 2.3625         # (24): 2362.5 with masses in grams → 2.3625 with kg
    beam = Beam(
        masses=[0.054],
        stiffness=[[-ei]],
        input=[ei],
        coupling=[-c],
        coupling_motor=c,
    )
    return Arm("single-mass", beam, paper_motor(), Maneuver(distance=0.3, duration=1.0))


def _two_mass() -> Arm:
    scale = 0.054 / 0.12136
    stiffness = scale * np.array([[-176.6032, 110.377], [27.59425, -22.0754]])  # (29)
    inputs = scale * np.array([66.2262, -5.51885])
    beam = Beam(
        masses=[0.054, 0.054],
        stiffness=stiffness,
        input=inputs,
        coupling=[-6.159 * LBF_IN, 2.053 * LBF_IN],  # (28)
        coupling_motor=4.106 * LBF_IN,
    )
    return Arm("two-mass", beam, paper_motor(), Maneuver(distance=0.2, duration=0.4))


PRESETS = MappingProxyType({"single-mass": _single_mass, "two-mass": _two_mass})


def load_arm(name: str) -> Arm:
    """Return a preset arm by name (``"single-mass"`` or ``"two-mass"``)."""
    if not isinstance(name, str) or name not in PRESETS:
        raise ModelError(
            f"arm: unknown preset {describe(name)}; expected one of {', '.join(PRESETS)}"
        )
    return PRESETS[name]()
