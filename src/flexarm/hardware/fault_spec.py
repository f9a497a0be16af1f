"""Faults written on a command line: ``NAME:FIELD=VALUE,FIELD=VALUE…`` (``flexarm
virtual-arm --fault``).

``NAME`` is a fault of :mod:`flexarm.sim.faults` in lower case with hyphens
(``sensor-dropout`` for :class:`~flexarm.sim.faults.SensorDropout`), the fields are its
dataclass fields, and each value takes the unit of its field (a bare number is refused,
as everywhere on the command line)::

    sensor-dropout:channel=tip,start=0.5s,duration=30ms
    noise-burst:channel=masses,start=1s,duration=0.2s,std=5mrad
    payload-change:tip_mass=200g,start=2s
    friction-scale:factor=2
"""

from __future__ import annotations

import dataclasses
import re

from ..errors import FlexarmValueError
from ..sim import faults as sim_faults
from ..units import parse_quantity

__all__ = ["parse_fault", "FAULT_NAMES"]

#: Unit of each numeric field of the faults ("" for a plain number).
_UNITS = {"start": "s", "duration": "s", "std": "rad", "offset": "rad", "resolution": "rad",
          "tip_mass": "kg", "current_limit": "A", "factor": ""}


def _kebab(name: str) -> str:
    return re.sub(r"(?<!^)(?=[A-Z])", "-", name).lower()


#: The faults by command-line name (SampleJitter excluded: a real clock has real jitter).
FAULT_NAMES = {_kebab(name): getattr(sim_faults, name) for name in sim_faults.__all__
               if isinstance(getattr(sim_faults, name), type)
               and issubclass(getattr(sim_faults, name), sim_faults.Fault)
               and getattr(sim_faults, name) not in (sim_faults.Fault, sim_faults.SampleJitter)}


def parse_fault(text: str, *, field: str = "--fault") -> sim_faults.Fault:
    """The fault ``text`` describes (module docstring).

    Raises
    ------
    FlexarmValueError
        Naming ``field``, the text and what was expected; a fault's own check
        (:class:`~flexarm.errors.SimulationError`) for a value it refuses.
    """
    name, _, rest = text.partition(":")
    cls = FAULT_NAMES.get(name.strip())
    if cls is None:
        raise FlexarmValueError(f"{field}: {text!r} names no fault; expected NAME:FIELD=VALUE,… "
                                f"with NAME one of {', '.join(FAULT_NAMES)}")
    fields = {f.name: f for f in dataclasses.fields(cls) if f.init}
    values = {}
    for item in filter(None, (part.strip() for part in rest.split(","))):
        key, equals, value = item.partition("=")
        key = key.strip()
        if not equals or key not in fields:
            raise FlexarmValueError(f"{field}: {text!r}: {item!r} is not FIELD=VALUE with FIELD "
                                    f"one of {', '.join(fields)} ({name})")
        unit = _UNITS.get(key)
        if key == "channel" or unit is None:
            values[key] = value.strip()
        elif unit == "":
            try:
                values[key] = float(value)
            except ValueError:
                raise FlexarmValueError(f"{field}: {text!r}: {key}={value!r}; expected a "
                                        "number") from None
        else:
            values[key] = parse_quantity(value.strip(), unit, field=f"{field} {name} {key}",
                                         require_unit=True)
    missing = [key for key, f in fields.items() if key not in values
               and f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING]
    if missing:
        raise FlexarmValueError(f"{field}: {text!r} lacks {', '.join(missing)}; expected "
                                f"{name}:{','.join(f'{k}=…' for k in fields)}")
    return cls(**values)
