"""Sweep grids: :func:`scenario_grid` (every combination) and :func:`random_scenarios`
(Monte Carlo over the same ranges), lists of :class:`~flexarm.analysis.batch.Scenario`.

Part of :mod:`flexarm.analysis.sweep` (docs/sweeps.md).
"""

from __future__ import annotations

from typing import Iterable

from ...errors import describe
from ..batch import (Scenario, ScenarioError)


__all__ = ["scenario_grid", "random_scenarios", "MAX_SWEEP_RUNS"]

MAX_SWEEP_RUNS = 100_000
"""The most runs ``flexarm sweep`` starts in one go: the size of the grid (payloads ×
friction scales × noise levels × controllers × seeds) or ``--samples`` × controllers.
At a few ms a run that is minutes of CPU and a table of tens of MB; split a larger
study into several sweeps."""


def _values(name: str, values) -> list:
    if isinstance(values, (int, float)) and not isinstance(values, bool):
        return [values]
    if isinstance(values, (str, bytes)) or not isinstance(values, Iterable):
        raise ScenarioError(f"{name}: expected a sequence of values, got {describe(values)}"
                            + (" (use parse_range for text)" if isinstance(values, str) else ""))
    items = list(values)
    if not items:
        raise ScenarioError(f"{name}: expected at least one value, got an empty sequence")
    return items


def scenario_grid(arm: str, payloads, controllers, friction_scales=(1.0,), noises=(1e-4,),
                  seeds=(0,)) -> list[Scenario]:
    """Every combination, as a list of :class:`Scenario`.

    Order (outermost first): friction scale, noise, payload, controller, seed — so
    consecutive rows of a table differ by seed, then by controller. Values are taken as
    given (SI: kg, rad); each is validated by :class:`Scenario`.
    """
    payloads = _values("payloads", payloads)
    controllers = [controllers] if isinstance(controllers, str) else _values("controllers", controllers)
    friction_scales = _values("friction_scales", friction_scales)
    noises = _values("noises", noises)
    seeds = _values("seeds", seeds)
    return [Scenario(arm=arm, payload_kg=payload, controller=controller, friction_scale=friction,
                     mass_noise_rad=noise, seed=seed)
            for friction in friction_scales for noise in noises for payload in payloads
            for controller in controllers for seed in seeds]


def _bounds(name: str, values) -> tuple[float, float]:
    items = [float(v) for v in _values(name, values)]
    return min(items), max(items)


def random_scenarios(arm: str, controllers, *, samples: int, payloads, friction_scales=(1.0,),
                     noises=(1e-4,), seed: int = 0) -> list[Scenario]:
    """``samples`` random points, each run with every controller (paired comparison).

    Each point draws its payload, friction scale and noise independently and uniformly
    between the smallest and largest of the given values (a single value is fixed), and
    a noise seed, from ``numpy.random.default_rng(seed)``: the same ``seed`` gives the
    same scenarios. Order: point, then controller.
    """
    import numpy as np

    if isinstance(samples, bool) or not isinstance(samples, int) or samples < 1:
        raise ScenarioError(f"samples: expected an integer >= 1, got {describe(samples)}")
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise ScenarioError(f"seed: expected an integer >= 0, got {describe(seed)}")
    controllers = [controllers] if isinstance(controllers, str) else _values("controllers", controllers)
    ranges = [_bounds("payloads", payloads), _bounds("friction_scales", friction_scales),
              _bounds("noises", noises)]
    rng = np.random.default_rng(seed)
    points = rng.uniform([low for low, _ in ranges], [high for _, high in ranges],
                         size=(samples, 3))
    seeds = rng.integers(0, 2**31 - 1, size=samples)
    return [Scenario(arm=arm, payload_kg=float(payload), controller=controller,
                     friction_scale=float(friction), mass_noise_rad=float(noise),
                     seed=int(run_seed))
            for (payload, friction, noise), run_seed in zip(points, seeds)
            for controller in controllers]
