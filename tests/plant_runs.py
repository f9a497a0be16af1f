"""Helpers of the plant tests: nominal runs of an arm with the plant's integrator or
tables changed, compared event by event."""

import functools
import importlib

import numpy as np
from numpy.testing import assert_allclose

import flexarm

EXAMPLE = "examples/distributed-beam.toml"


def example_beam_file(tmp_path, lumps: int) -> str:
    """The example beam file with ``lumps`` lumps (written under ``tmp_path``)."""
    path = tmp_path / f"beam{lumps}.toml"
    with open(EXAMPLE, encoding="utf-8") as handle:
        path.write_text(handle.read().replace("lumps = 10", f"lumps = {lumps}"))
    return str(path)


def run_with_tables(monkeypatch, arm, duration, exact=False, sensors=None, **changes):
    """The nominal run of ``arm`` (ideal sensors unless ``sensors``) on the plant
    integrated with ``exact`` (:class:`flexarm.sim.plant.Plant`: ``False`` the order-4
    Taylor steps, ``True`` the exact step maps, ``None`` the default), its tables changed
    by ``changes`` (e.g. ``composed=False``: single steps everywhere)."""
    import flexarm.sim.plant as plant
    from flexarm.sim import Sensors

    simulate = importlib.import_module("flexarm.sim.simulate")  # the module, not the function

    ctrl = flexarm.build_controller(arm, "nominal")
    with monkeypatch.context() as patch:
        patch.setattr(simulate, "Plant", functools.partial(plant.Plant, exact=exact))
        if changes:
            tables = plant.Plant.tables
            patch.setattr(plant.Plant, "tables",
                          lambda self, period: tables(self, period)._replace(**changes))
        return flexarm.simulate(arm, ctrl, duration=duration,
                                sensors=Sensors.ideal() if sensors is None else sensors)


def assert_same_run(fast, slow, tolerance, events, event_tolerance=None, rtol=1e-7):
    """The same friction events (more than ``events``; kinds, and times to
    ``event_tolerance`` [s], default ``tolerance``, plus ``rtol`` of the time) and mass
    angles to ``tolerance`` [rad] (plus ``rtol``)."""
    assert len(fast.events) == len(slow.events) > events
    assert [kind for _, kind in fast.events] == [kind for _, kind in slow.events]
    assert_allclose([t for t, _ in fast.events], [t for t, _ in slow.events],
                    atol=tolerance if event_tolerance is None else event_tolerance, rtol=rtol)
    assert_allclose(fast.mass_angles, slow.mass_angles, atol=tolerance, rtol=rtol)


class Schedule:
    """A controller that plays a fixed current sequence (open loop)."""

    def __init__(self, currents, period=0.003):
        self.currents = np.asarray(currents, float)
        self.period = period

    def reset(self):
        self.k = 0

    def step(self, t, motor_angle, mass_angles):
        value = self.currents[min(self.k, self.currents.size - 1)]
        self.k += 1
        return value
