"""Benchmark (a): one two-mass adaptive experiment (133 g tip, 4.9 s simulated) run by

- ``flexarm.simulate`` — one compiled loop calling the controller's own kernel;
- the loop a python-control user writes today: a Python controller every 3 ms and
  ``scipy.integrate.solve_ivp`` over each interval with ``CF·sign(ω)`` friction
  (python-control cannot interconnect a continuous plant with a sampled controller),

as wall times, × real time and the ratio. The controller design (``build_controller``,
the same object for both) is done beforehand and not timed.

The per-run **Python overhead** is the wall time of a run minus the time spent inside
the compiled loop ``flexarm.sim.simulate._loop`` (timed by wrapping it here, in the
benchmark only). It is printed with the cost of one empty ``_loop`` call (numba's
dispatch and argument unboxing, counted inside the loop time) and a cProfile summary of
``--profile-runs`` runs (top 15 by cumulative time, then by own time).

    .venv/bin/python benchmarks/single_run.py [--repeat N] [--profile-runs N]
"""

import argparse
import cProfile
import importlib
import inspect
import io
import pstats
import time

import numba
import numpy as np
from scipy.integrate import solve_ivp

import flexarm
from flexarm.sim.plant import Plant, advance, work_arrays

# the module (``flexarm.sim.simulate`` as an attribute is the function it exports)
S = importlib.import_module("flexarm.sim.simulate")
controller_step = S._controller_step

DURATION = 4.9  # s: the adaptive experiment's horizon
PAYLOAD = 0.133  # kg


class TimedLoop:
    """Wraps ``S._loop``: accumulates the wall time of its calls."""

    def __init__(self, original) -> None:
        self.original = original
        self.seconds = 0.0
        self.calls = 0

    def __call__(self, *args):
        start = time.perf_counter()
        status = self.original(*args)
        self.seconds += time.perf_counter() - start
        self.calls += 1
        return status

    def reset(self) -> None:
        self.seconds, self.calls = 0.0, 0


def solve_ivp_loop(actual, ctrl, duration: float) -> None:
    """The straightforward loop: solve_ivp (RK45, rtol 1e-8) per sample interval."""
    f, g = Plant(actual).linear_matrices()
    cf, j, limit = actual.motor.coulomb_friction, actual.motor.inertia, actual.motor.current_limit
    n = actual.n

    def rhs(t, x, current):
        dx = f @ x + g * current
        dx[1] -= cf * np.sign(x[1]) / j
        return dx

    x = np.zeros(2 * n + 2)
    ctrl.reset()
    held = 0.0
    for k in range(int(round(duration / ctrl.period))):
        t = k * ctrl.period
        current = ctrl.step(t, x[0], x[2:2 + n].copy())
        sol = solve_ivp(rhs, (t, t + ctrl.period), x, args=(min(max(held, -limit), limit),),
                        rtol=1e-8, atol=1e-10)
        x = sol.y[:, -1]
        held = current


def empty_loop_call(actual, ctrl, repeat: int = 2000) -> float:
    """Median wall time [s] of a ``_loop`` call that returns at once (its resume index
    past the last sample): numba's dispatch and the unboxing of its arguments."""
    captured = {}
    original = S._loop

    def capture(*args):
        captured["args"] = args
        return original(*args)

    S._loop = capture
    try:
        flexarm.simulate(actual, ctrl, seed=0)
    finally:
        S._loop = original
    args = list(captured["args"])
    names = list(inspect.signature(original.py_func).parameters)
    at_loop, at_times = names.index("loop"), names.index("times")
    loop = args[at_loop].copy()
    loop[:] = (args[at_times].size, 0.0, 0.0)  # resume after the last sample: nothing to do
    args[at_loop] = loop
    times = np.empty(repeat)
    for i in range(repeat):
        start = time.perf_counter()
        original(*args)
        times[i] = time.perf_counter() - start
    return float(np.median(times))


@numba.njit
def _plant_only(pt, x, regime, currents, times, events, counts, work):
    """The plant kernel alone over a run's applied currents."""
    for k in range(currents.size - 1):
        if not advance(pt, x, regime, currents[k], times[k], events, counts, work):
            return False
    return True


@numba.njit
def _controller_only(kind, d, s, log, clock, motors, masses, start, out):
    """The controller's compiled step alone over a run's measurements, from sample
    ``start``; returns ``(k, status)`` where it must go back to Python (or the end)."""
    for k in range(start, clock.size):
        current, status = controller_step(kind, d, s, log, clock[k], motors[k], masses[k])
        if status:
            return k, status, current
        out[k] = current
    return clock.size, 0, 0.0


def loop_breakdown(actual, ctrl, result, repeat: int = 50) -> dict:
    """Median time [s] of the plant kernel alone and of the controller kernel alone
    (both compiled loops over the run's own currents / measurements) — the two parts
    of ``_loop``; the rest is sensors, recording and the loop itself."""
    plant = Plant(actual)
    pt = plant.tables(ctrl.period)
    times = np.arange(result.t.size) * ctrl.period
    plant_times, ok = [], True
    for _ in range(repeat + 1):
        state = plant.initial_state(0.0)
        x = state.x.copy()
        regime = np.array([state.mode, state.direction], dtype=np.int64)
        events = np.empty((16 * result.t.size + 64, 2))
        counts = np.zeros(1, dtype=np.int64)
        work = work_arrays(x.size)
        start = time.perf_counter()
        ok = _plant_only(pt, x, regime, result.current, times, events, counts, work) and ok
        plant_times.append(time.perf_counter() - start)
    same = bool(np.allclose(x[2:2 + actual.n], result.mass_angles[-1], rtol=0, atol=1e-12))
    out = np.empty(result.t.size)
    control_times, python_times = [], []
    for _ in range(repeat + 1):
        ctrl.reset()
        k, python = 0, 0.0
        start = time.perf_counter()
        while k < times.size:
            k, status, current = _controller_only(
                ctrl.kind, ctrl.design_array, ctrl.state_array, ctrl.guard.log.array, times,
                result.measured_motor_angle, result.measured_mass_angles, k, out)
            if k == times.size:
                break
            pause = time.perf_counter()
            if status & 1:
                ctrl.guard.events  # noqa: B018 - drains the log
            if status & 2:
                ctrl.service()
            else:
                out[k] = current
                k += 1
            python += time.perf_counter() - pause
        control_times.append(time.perf_counter() - start - python)
        python_times.append(python)
    return {"plant": float(np.median(plant_times[1:])), "plant_ok": ok and same,
            "events": int(counts[0]),
            "controller": float(np.median(control_times[1:])),
            "service": float(np.median(python_times[1:])),
            "controller_ok": bool(np.array_equal(out, result.current_command))}


def parts(actual, ctrl, repeat: int = 200) -> dict:
    """Median time [s] of Python pieces of a run, each alone (as ``simulate`` calls them)."""
    from flexarm.sim.faults import FaultInjector
    from flexarm.sim.sensors import Sensors

    steps = int(round(DURATION / ctrl.period))
    n = actual.n
    out = {}
    pieces = (
        ("Plant(arm) + tables", lambda: Plant(actual).tables(ctrl.period)),
        ("default_rng + noise draws",
         lambda: Sensors().draws(np.random.default_rng(0), steps + 1, n)),
        ("FaultInjector", lambda: FaultInjector((), n=n, period=ctrl.period, steps=steps, seed=0)),
        ("output arrays", lambda: (S._outputs(steps, n, len(ctrl.SIGNALS)),
                                   np.empty((16 * steps + 64, 2)))),
        ("controller.reset()", ctrl.reset),
        ("2x work_arrays", lambda: (work_arrays(2 * n + 2), work_arrays(2 * n + 2))),
    )
    for name, work in pieces:
        times = []
        for _ in range(repeat):
            start = time.perf_counter()
            work()
            times.append(time.perf_counter() - start)
        out[name] = float(np.median(times))
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=200, help="timed runs (default 200)")
    parser.add_argument("--profile-runs", type=int, default=50, help="runs under cProfile (default 50)")
    parser.add_argument("--solve-ivp-seconds", type=float, default=1.0,
                        help="simulated seconds of the solve_ivp loop (default 1)")
    args = parser.parse_args()

    nominal = flexarm.load_arm("two-mass")
    start = time.perf_counter()
    ctrl = flexarm.build_controller(nominal, "adaptive")
    design = time.perf_counter() - start
    actual = nominal.with_tip_mass(PAYLOAD)
    start = time.perf_counter()
    first_result = flexarm.simulate(actual, ctrl, seed=0)  # loads (or compiles) the kernels
    first = time.perf_counter() - start
    assert first_result.t.size == int(round(DURATION / ctrl.period)) + 1

    timed = TimedLoop(S._loop)
    S._loop = timed
    service = TimedLoop(ctrl.service)  # the retuning on the estimate, done in Python
    ctrl.service = service
    try:
        for _ in range(5):  # warm caches
            flexarm.simulate(actual, ctrl, seed=0)
        walls, loops, calls = np.empty(args.repeat), np.empty(args.repeat), 0
        services = np.empty(args.repeat)
        for i in range(args.repeat):
            timed.reset()
            service.reset()
            start = time.perf_counter()
            flexarm.simulate(actual, ctrl, seed=0)
            walls[i] = time.perf_counter() - start
            loops[i] = timed.seconds
            services[i] = service.seconds
            calls = timed.calls
        overhead = walls - loops

        profiler = cProfile.Profile()
        profiler.enable()
        for _ in range(args.profile_runs):
            flexarm.simulate(actual, ctrl, seed=0)
        profiler.disable()
    finally:
        S._loop = timed.original
        del ctrl.service
    empty = empty_loop_call(actual, ctrl)
    breakdown = loop_breakdown(actual, ctrl, first_result)
    pieces = parts(actual, ctrl)

    start = time.perf_counter()
    solve_ivp_loop(actual, ctrl, args.solve_ivp_seconds)
    naive = (time.perf_counter() - start) / args.solve_ivp_seconds

    result = first_result
    print(f"two-mass adaptive, {PAYLOAD * 1e3:.0f} g tip, {DURATION} s simulated "
          f"({result.t.size} samples, {len(result.events)} friction events, estimate "
          f"{result.payload_estimate * 1e3:.1f} g)")
    print(f"design (build_controller, not timed below): {design * 1e3:.1f} ms; first "
          f"simulate() in this process (kernels loaded or compiled): {first:.3f} s")
    median, best = float(np.median(walls)), float(walls.min())
    print(f"flexarm.simulate: median {median * 1e3:.3f} ms, best {best * 1e3:.3f} ms "
          f"of {args.repeat} runs -> {DURATION / median:.0f}x real time (median), "
          f"{DURATION / best:.0f}x (best)")
    print(f"  inside the compiled loop (_loop, {calls} call(s) per run): median "
          f"{np.median(loops) * 1e3:.3f} ms; of it one empty _loop call (dispatch + "
          f"unboxing) costs {empty * 1e6:.1f} us")
    print(f"    the loop's parts, each alone in a compiled loop over this run: plant "
          f"{breakdown['plant'] * 1e3:.3f} ms ({breakdown['events']} friction events; same "
          f"trajectory: {breakdown['plant_ok']}), controller kernel "
          f"{breakdown['controller'] * 1e3:.3f} ms (same currents: "
          f"{breakdown['controller_ok']}); the rest (sensors, recording) "
          f"{(np.median(loops) - breakdown['plant'] - breakdown['controller']) * 1e3:.3f} ms")
    print(f"  per-run Python overhead (wall - loop): median {np.median(overhead) * 1e3:.3f} ms, "
          f"min {overhead.min() * 1e3:.3f} ms, p90 {np.percentile(overhead, 90) * 1e3:.3f} ms")
    print(f"    of it the retuning on the estimate (controller.service, in Python) median "
          f"{np.median(services) * 1e3:.3f} ms; the rest "
          f"{np.median(overhead - services) * 1e3:.3f} ms; alone: "
          + ", ".join(f"{name} {value * 1e3:.3f} ms" for name, value in pieces.items()))
    print(f"solve_ivp loop: {naive:.4f} wall s per simulated s -> {1 / naive:.1f}x real time; "
          f"flexarm.simulate is {naive * DURATION / median:.0f}x faster (median)")

    for order in ("cumulative", "tottime"):
        text = io.StringIO()
        stats = pstats.Stats(profiler, stream=text)
        stats.sort_stats(order).print_stats(15)
        print(f"\ncProfile of {args.profile_runs} runs, top 15 by {order} time "
              f"(the profiler inflates Python-side costs):")
        lines = text.getvalue().splitlines()
        body = [line for line in lines if line.strip()]
        start_at = next(i for i, line in enumerate(body) if "ncalls" in line)
        print("  " + body[0].strip())
        for line in body[start_at:]:
            print(line)


if __name__ == "__main__":
    main()
