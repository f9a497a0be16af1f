"""Batches of independent runs (``Scenario`` → run record), in parallel over local cores.

A :class:`Scenario` names everything one run needs: the arm (preset or arm file), the
actual tip mass, the controller kind, a Coulomb-friction scale on the actual motor, the
mass-angle sensor noise and the noise seed. The controller is always designed for the
*nominal* arm (the arm file's tip mass); the scenario changes only the actual plant.

:func:`run_scenario` never raises for a bad run: a run that raises (``FlexarmError`` or
any other ``Exception``) or whose metrics are not finite becomes a record with
``stable=False`` and an ``error`` string. :func:`run_batch` runs scenarios in worker
processes (``concurrent.futures.ProcessPoolExecutor``); each run is seeded and builds its
own controller, so the table does not depend on the number of workers, and its rows are
in scenario order.

Runs use :func:`flexarm.sim.simulate` (one compiled loop: the controllers' own kernels).
Each process designs a controller once per (arm, controller kind) and reuses it for every
scenario with that arm: the design is the nominal one and does not depend on the
scenario's payload, friction, noise or seed.

>>> from flexarm.analysis.batch import Scenario, run_batch
>>> table = run_batch([Scenario("single-mass", 0.054, "adaptive")], workers=1)
"""

from __future__ import annotations

import functools
import math
import multiprocessing
import operator
import os
import time
from concurrent.futures import ProcessPoolExecutor
from dataclasses import asdict, dataclass
from typing import Iterable, Sequence

from ..errors import FlexarmError, FlexarmValueError, describe, positive_number
from ..names import SCENARIO_CONTROLLERS

__all__ = ["Scenario", "ScenarioError", "run_scenario", "run_batch", "records_frame",
           "RECORD_COLUMNS", "METRIC_COLUMNS"]

#: The paper's controllers, then the baselines of docs/comparison.md; ``"oracle"`` is the
#: nominal controller designed for the scenario's true tip mass
#: (:data:`flexarm.names.SCENARIO_CONTROLLERS`).
CONTROLLERS = SCENARIO_CONTROLLERS

METRIC_COLUMNS = ("payload_estimate_kg", "rms_tip_error_rad", "max_tip_error_rad",
                  "final_tip_error_rad", "max_current_A", "stable", "duration_s")

# Column order of every batch/sweep table: the run record, then the scenario's own fields.
RECORD_COLUMNS = ("scenario_index", "experiment", "figure", "arm", "payload_kg", "controller",
                  "payload_estimate_kg", "payload_estimate_std_kg", "rms_tip_error_rad", "max_tip_error_rad",
                  "final_tip_error_rad", "max_current_A", "stable", "seed", "duration_s",
                  "settling_time_s", "motion_rms_tip_error_rad", "motion_max_tip_error_rad",
                  "saturated_fraction", "completed", "phase_reached", "incomplete_reason",
                  "friction_scale", "mass_noise_rad", "wall_time_s", "error",
                  "hold_s", "residual_vibration_rad")

_FINITE_FIELDS = ("rms_tip_error_rad", "max_tip_error_rad", "final_tip_error_rad",
                  "max_current_A", "duration_s")


class ScenarioError(FlexarmValueError):
    """A scenario (or a batch/sweep setting) is invalid."""


def _finite(name: str, value, *, positive: bool, unit: str) -> float:
    return positive_number(name, value, error=ScenarioError, allow_zero=not positive, unit=unit)


@dataclass(frozen=True)
class Scenario:
    """One run of a sweep.

    Parameters
    ----------
    arm
        Preset name (``"single-mass"``, ``"two-mass"``) or path of an arm file. Only the
        type is checked here; an arm that cannot be loaded gives an error *row*.
    payload_kg
        Actual tip mass, payload included [kg], > 0.
    controller
        One of :data:`CONTROLLERS`: ``"nominal"``, ``"adaptive"``, the baselines
        ``"zv"``, ``"zvd"``, ``"ei"``, ``"robust"`` (:func:`flexarm.build_controller`) or
        ``"oracle"`` (the nominal controller designed for ``payload_kg``).
    friction_scale
        Factor on the actual motor's Coulomb (and static) friction, >= 0 (1 = as in
        the arm file).
    mass_noise_rad
        Standard deviation of the mass-angle sensor noise [rad], >= 0.
    seed
        Seed of the sensor noise, an integer >= 0.
    hold_s
        Time simulated after the controller's ``horizon`` [s], >= 0; with a hold the
        record's ``residual_vibration_rad`` is the largest ``|θnr(end) − θn|`` over it.
    """

    arm: str
    payload_kg: float
    controller: str
    friction_scale: float = 1.0
    mass_noise_rad: float = 1e-4
    seed: int = 0
    hold_s: float = 0.0

    def __post_init__(self) -> None:
        if isinstance(self.arm, os.PathLike):
            object.__setattr__(self, "arm", os.fspath(self.arm))
        if not isinstance(self.arm, str) or not self.arm.strip():
            raise ScenarioError(f"arm: expected a preset name or an arm file path (non-empty "
                                f"string), got {describe(self.arm)}")
        object.__setattr__(self, "payload_kg",
                           _finite("payload_kg", self.payload_kg, positive=True, unit="kg"))
        if self.controller not in CONTROLLERS:
            raise ScenarioError(f"controller: expected one of {', '.join(CONTROLLERS)}, "
                                f"got {describe(self.controller)}")
        object.__setattr__(self, "friction_scale",
                           _finite("friction_scale", self.friction_scale, positive=False, unit=""))
        object.__setattr__(self, "mass_noise_rad",
                           _finite("mass_noise_rad", self.mass_noise_rad, positive=False, unit="rad"))
        try:
            seed = None if isinstance(self.seed, bool) else operator.index(self.seed)
        except TypeError:
            seed = None
        if seed is None or seed < 0:
            raise ScenarioError(f"seed: expected an integer >= 0, got {describe(self.seed)}")
        object.__setattr__(self, "seed", seed)
        object.__setattr__(self, "hold_s", _finite("hold_s", self.hold_s, positive=False, unit="s"))


def _error_record(scenario: Scenario, error: str, wall: float) -> dict:
    return {
        "experiment": "sweep", "figure": None, "arm": scenario.arm,
        "payload_kg": scenario.payload_kg, "controller": scenario.controller,
        "payload_estimate_kg": None, "payload_estimate_std_kg": None,
        "rms_tip_error_rad": math.nan,
        "max_tip_error_rad": math.nan, "final_tip_error_rad": math.nan,
        "max_current_A": math.nan, "stable": False, "seed": scenario.seed,
        "duration_s": math.nan, "settling_time_s": None, "motion_rms_tip_error_rad": math.nan,
        "motion_max_tip_error_rad": math.nan, "saturated_fraction": math.nan,
        "completed": False, "phase_reached": None, "incomplete_reason": error,
        "friction_scale": scenario.friction_scale,
        "mass_noise_rad": scenario.mass_noise_rad, "wall_time_s": wall, "error": error,
        "hold_s": scenario.hold_s, "residual_vibration_rad": math.nan,
    }


def _arm_key(arm: str) -> tuple:
    """Cache key of an arm: the name, and for a file its size and modification time
    (an edited file is designed anew)."""
    try:
        stat = os.stat(arm)
    except OSError:
        return (arm,)
    return (os.path.abspath(arm), stat.st_size, stat.st_mtime_ns)


@functools.lru_cache(maxsize=64)
def _design(key: tuple, controller: str, tip_mass: float | None):
    from ..control.design import build_controller
    from ..model.presets import load_arm

    nominal = load_arm(key[0])
    if controller == "oracle":
        return nominal, build_controller(nominal.with_tip_mass(tip_mass), "nominal")
    return nominal, build_controller(nominal, controller)


def nominal_design(arm: str, controller: str, payload_kg: float | None = None):
    """``(nominal arm, controller)`` for a scenario's arm, designed once per process (the
    ``"oracle"`` once per payload: it is designed for the true tip mass ``payload_kg``).

    Errors are not cached: a failing design raises again on the next call.
    """
    return _design(_arm_key(arm), controller, payload_kg if controller == "oracle" else None)


def run_scenario(scenario: Scenario) -> dict:
    """Simulate ``scenario``; its run record plus the scenario's fields. Never raises
    for a bad run (see the module docstring); ``KeyboardInterrupt`` still propagates.

    Fields: those of :func:`flexarm.analysis.metrics.run_record` (``experiment`` is
    ``"sweep"``, ``arm`` is the arm's name), then ``friction_scale``,
    ``mass_noise_rad``, ``wall_time_s`` (wall-clock time of the simulation, plus the
    controller design the first time an arm is seen in the process) and ``error``
    (``None`` for a good run). ``duration_s`` is the simulated time.
    """
    if not isinstance(scenario, Scenario):
        raise ScenarioError(f"scenario: expected a Scenario, got {describe(scenario)}")
    from ..sim.sensors import Sensors
    from ..sim.simulate import simulate
    from .metrics import residual_vibration, run_record

    start = time.perf_counter()
    try:
        nominal, controller = nominal_design(scenario.arm, scenario.controller,
                                             scenario.payload_kg)
        actual = nominal.with_tip_mass(scenario.payload_kg)
        if scenario.friction_scale != 1.0:
            actual = actual.with_motor(actual.motor.with_friction_scale(scenario.friction_scale))
        sensors = Sensors(mass_noise=scenario.mass_noise_rad)
        duration = None if not scenario.hold_s else controller.horizon + scenario.hold_s
        result = simulate(actual, controller, seed=scenario.seed, sensors=sensors,
                          duration=duration)
        record = run_record(result, experiment="sweep", figure=None,
                            controller=scenario.controller)
        residual = residual_vibration(result, scenario.hold_s) if scenario.hold_s else math.nan
    except FlexarmError as exc:
        return _error_record(scenario, str(exc), time.perf_counter() - start)
    except Exception as exc:  # a bug or a numerical failure: one row, not a lost sweep
        return _error_record(scenario, f"{type(exc).__name__}: {exc}", time.perf_counter() - start)
    record["friction_scale"] = scenario.friction_scale
    record["mass_noise_rad"] = scenario.mass_noise_rad
    record["wall_time_s"] = time.perf_counter() - start
    record["error"] = None
    record["hold_s"] = scenario.hold_s
    record["residual_vibration_rad"] = residual
    bad = [name for name in _FINITE_FIELDS if not math.isfinite(record[name])]
    estimate = record["payload_estimate_kg"]
    if estimate is not None and not math.isfinite(estimate):
        bad.append("payload_estimate_kg")
    if bad:
        record["stable"] = False
        record["error"] = "non-finite " + ", ".join(f"{name}={record[name]}" for name in bad)
    return record


def records_frame(records: Sequence[dict], indices: Sequence[int] | None = None):
    """A ``pandas.DataFrame`` of run records in the columns ``RECORD_COLUMNS``."""
    import pandas as pd

    indices = range(len(records)) if indices is None else indices
    rows = [{"scenario_index": int(i), **record} for i, record in zip(indices, records)]
    frame = pd.DataFrame(rows, columns=list(RECORD_COLUMNS))
    if not rows:  # give an empty table the dtypes a full one would have
        frame = frame.astype({"scenario_index": "int64", "payload_kg": "float64",
                              "stable": "bool", "seed": "int64"})
    for name in ("payload_estimate_kg", "rms_tip_error_rad", "max_tip_error_rad",
                 "final_tip_error_rad", "max_current_A", "duration_s", "friction_scale",
                 "mass_noise_rad", "wall_time_s", "hold_s", "residual_vibration_rad"):
        frame[name] = frame[name].astype("float64")  # None → NaN, one dtype for parquet
    frame["stable"] = frame["stable"].astype(bool)
    frame["completed"] = frame["completed"].astype(bool)
    frame["figure"] = frame["figure"].astype("object")
    return frame


def check_scenarios(scenarios: Iterable[Scenario]) -> list[Scenario]:
    """``scenarios`` as a list, every item checked to be a :class:`Scenario`."""
    if isinstance(scenarios, Scenario):
        raise ScenarioError("scenarios: expected a list of Scenario, got a single Scenario")
    items = list(scenarios)
    for i, item in enumerate(items):
        if not isinstance(item, Scenario):
            raise ScenarioError(f"scenarios[{i}]: expected a Scenario, got {describe(item)}")
    return items


def check_workers(workers, *, field: str = "workers") -> int:
    """``workers`` as an integer >= 1, else :class:`ScenarioError`."""
    if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
        raise ScenarioError(f"{field}: expected an integer >= 1, got {describe(workers)}")
    return workers


def available_cores() -> int:
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except (AttributeError, OSError):
        return max(1, os.cpu_count() or 1)


def run_chunk(chunk: Sequence[Scenario]) -> list[dict]:
    """The records of ``chunk``, run serially in order (one task of a batch or sweep)."""
    return [run_scenario(scenario) for scenario in chunk]


def run_batch(scenarios: Iterable[Scenario], *, workers: int | None = None,
              chunk_size: int | None = None):
    """Run ``scenarios`` and return their records as a ``pandas.DataFrame``.

    ``workers`` processes (default: the usable cores; ``1`` runs in this process). Rows
    are in scenario order (column ``scenario_index``) and identical, except
    ``wall_time_s``, for any number of workers.
    ``chunk_size``: scenarios per task (default: a few tasks per worker, so that the
    per-task overhead and each process's one-off design and kernel loading are shared).
    On ``KeyboardInterrupt`` the pending runs are cancelled and the interrupt re-raised.
    """
    items = check_scenarios(scenarios)
    workers = available_cores() if workers is None else check_workers(workers)
    workers = max(1, min(workers, len(items)))
    if workers == 1:
        return records_frame(run_chunk(items))
    if chunk_size is None:
        chunk_size = max(1, math.ceil(len(items) / (4 * workers)))
    chunk_size = check_workers(chunk_size, field="chunk_size")
    chunks = [items[i:i + chunk_size] for i in range(0, len(items), chunk_size)]
    context = multiprocessing.get_context("spawn")  # no fork of a threaded parent
    executor = ProcessPoolExecutor(max_workers=workers, mp_context=context)
    try:
        futures = [executor.submit(run_chunk, chunk) for chunk in chunks]
        records = [record for future in futures for record in future.result()]
    except BaseException:
        executor.shutdown(wait=False, cancel_futures=True)
        raise
    executor.shutdown(wait=True)
    return records_frame(records)


def scenario_fields(scenario: Scenario) -> dict:
    """The scenario as a plain dict (for logs and error messages)."""
    return asdict(scenario)
