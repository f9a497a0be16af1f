"""Issue 12: can a faster inner loop stabilise the undamped example beam?

For 10 and 40 lumps without structural damping, the motor loop is designed for each
period (``design_motor_loop``) and ``build_controller(arm, "adaptive",
motor_loop=...)`` is asked for a design; it either succeeds (the slowest pole of the loop
that runs on the full arm is printed) or refuses with a ``DesignError`` (its slowest
poles are printed). docs/distributed-beams.md quotes the result.

    PYTHONPATH=src .venv/bin/python benchmarks/undamped_inner_loop.py [--periods 0.003 0.002 0.001 0.0005]
"""

import argparse
import sys

import flexarm
from flexarm.control.design import running_loop_poles
from flexarm.control.motor_loop_design import design_motor_loop
from flexarm.errors import DesignError

from beam_adaptive import example_beam


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--lumps", type=int, nargs="+", default=[10, 40])
    parser.add_argument("--periods", type=float, nargs="+", default=[0.003, 0.002, 0.001, 0.0005])
    args = parser.parse_args(argv)
    for lumps in args.lumps:
        arm = example_beam(lumps, 0.0)
        for period in args.periods:
            loop = design_motor_loop(arm.motor, period=period)
            try:
                ctrl = flexarm.build_controller(arm, "adaptive", motor_loop=loop.design)
            except DesignError as error:
                slowest = str(error).split("slowest poles ")[1].split(" 1/s")[0]
                print(f"{lumps} lumps, inner loop {period * 1e3:g} ms: refused, slowest poles {slowest}")
                continue
            print(f"{lumps} lumps, inner loop {period * 1e3:g} ms: designed, slowest pole "
                  f"{running_loop_poles(ctrl).real.max():.3g} 1/s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
