"""Benchmark (issue 12): design of the distributed beam of examples/distributed-beam.toml
as the number of lumps grows, and the loop that runs.

For each number of lumps (default 3, 10, 40, 100) and damping (0 and 0.005), in one
process that has already imported flexarm and built one controller (imports and
kernels loaded; the python-control import alone is about 3.5 s on this machine and is
not counted):

- ``build_controller(arm, "adaptive")``: wall time [s], the design modes, whether the
  feedback was re-tuned, the slowest pole of the loop that runs on the full arm
  [1/s] (or the ``DesignError``);
- ``design_report``: wall time [s];
- ``flexarm design FILE``: wall time of the whole command in a subprocess (imports
  included), with ``--cli``.

Run from a worktree (its sources first on the path) to measure that tree:

    PYTHONPATH=src .venv/bin/python benchmarks/distributed_beam.py [--lumps 3 10 40 100] [--cli]
"""

import argparse
import os
import subprocess
import sys
import tempfile
import time
import tomllib

import flexarm
from flexarm.errors import DesignError, ModelError
from flexarm.model.arm_file import parse_arm

EXAMPLE = os.path.join(os.path.dirname(__file__), "..", "examples", "distributed-beam.toml")


def beam_text(lumps: int, damping: float) -> str:
    """The example file with ``lumps`` lumps, ``damping`` (none if 0) and default sensors."""
    with open(EXAMPLE) as f:
        text = f.read()
    lines = [line for line in text.splitlines()
             if not line.startswith(("[sensors]", "positions", "damping"))]
    text = "\n".join(lines).replace("lumps = 10", f"lumps = {lumps}"
                                    + (f"\ndamping = {damping}" if damping else ""))
    return text + "\n"


def arm_for(lumps: int, damping: float):
    """The beam of examples/distributed-beam.toml with ``lumps`` and ``damping``, default
    sensors (``None`` for a damped beam in a tree before issue 12)."""
    try:
        return parse_arm(tomllib.loads(beam_text(lumps, damping)))
    except ModelError:
        return None


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--lumps", type=int, nargs="+", default=[3, 10, 40, 100])
    parser.add_argument("--cli", action="store_true", help="also time `flexarm design FILE`")
    args = parser.parse_args()
    from flexarm.analysis.design_report import design_report
    try:
        from flexarm.control.design import running_loop_poles
    except ImportError:       # a tree before issue 12
        running_loop_poles = None
    flexarm.build_controller(flexarm.load_arm("two-mass"))    # imports, kernels
    print(f"flexarm from {os.path.dirname(flexarm.__file__)}")
    print("| lumps | damping | build [s] | modes | tuning | slowest pole, full loop [1/s] "
          "| report [s] | flexarm design [s] |")
    print("|---|---|---|---|---|---|---|---|")
    for lumps in args.lumps:
        for damping in (0.0, 0.005):
            arm = arm_for(lumps, damping)
            if arm is None:
                continue
            t0 = time.perf_counter()
            try:
                ctrl = flexarm.build_controller(arm, "adaptive")
            except DesignError as exc:
                build = time.perf_counter() - t0
                print(f"| {lumps} | {damping:g} | {build:.2f} | - | - | DesignError: "
                      f"{str(exc)[:90]}... | - | - |")
                continue
            build = time.perf_counter() - t0
            reduction = getattr(ctrl, "reduction", None)
            modes = arm.n if reduction is None else reduction.modes
            slowest = (running_loop_poles(ctrl).real.max() if running_loop_poles else float("nan"))
            t0 = time.perf_counter()
            report = design_report(arm, ctrl)
            elapsed = time.perf_counter() - t0
            if running_loop_poles is None:
                slowest = max(p[0] for p in report["sampled_data_poles"])
            cli = "-"
            if args.cli:
                with tempfile.NamedTemporaryFile("w", suffix=".toml", delete=False) as f:
                    f.write(beam_text(lumps, damping))
                t0 = time.perf_counter()
                done = subprocess.run([sys.executable, "-m", "flexarm.cli", "design", f.name],
                                      capture_output=True, text=True)
                cli = f"{time.perf_counter() - t0:.2f} (exit {done.returncode})"
                os.unlink(f.name)
            print(f"| {lumps} | {damping:g} | {build:.2f} | {modes} | "
                  f"{getattr(ctrl.feedback, 'tuning', '-')} | {slowest:.3g} | {elapsed:.2f} | {cli} |")


if __name__ == "__main__":
    main()
