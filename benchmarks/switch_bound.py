"""Issue 13: how small the largest tip error of a single move can be, for a switch at a
given time after the motion starts, when the tip mass is known exactly and when it is
known only as well as the sensors allow.

For each true mass and switch time: the Cramér–Rao bound of the estimate's relative
standard deviation from the mass angles so far (``estimate_bound``, with ``--noise`` of
mass-angle noise), and the least possible largest error over the first second
(``switch_bound``) with the true mass, and for references fixed at the switch that must
serve the mass within one and two of those standard deviations. docs/single-move.md
quotes it.

    PYTHONPATH=src .venv/bin/python benchmarks/switch_bound.py [--noise 1e-3] [--payloads 0.133 0.162]
"""

import argparse
import sys

import flexarm
from flexarm.experiments.single_move import estimate_bound, switch_bound

TIMES = (0.06, 0.075, 0.09, 0.105)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--noise", type=float, default=1e-3, help="mass-angle noise [rad]")
    parser.add_argument("--payloads", type=float, nargs="+", default=[0.133, 0.162])
    args = parser.parse_args(argv)
    sensors = flexarm.Sensors(mass_noise=args.noise)
    print(f"mass-angle noise {args.noise * 1e3:g} mrad; per switch time after the motion "
          "starts: bound of the estimate's relative std; least max |θnr − θn| over 1 s "
          "[mrad] with the true mass / serving ±1 std / serving ±2 std")
    print("| true mass | " + " | ".join(f"switch {t:g} s" for t in TIMES) + " |")
    print("|---|" + "---|" * len(TIMES))
    for payload in args.payloads:
        cells = []
        for when in TIMES:
            spread = float(estimate_bound(payload, [when], sensors=sensors)["mass_angles"][0])
            values = [switch_bound(payload, when, spread=min(k * spread, 0.95))["max_error_rad"]
                      for k in (0, 1, 2)]
            cells.append(f"±{spread:.1%}: " + " / ".join(f"{v * 1e3:.1f}" for v in values))
        print(f"| {payload * 1e3:g} g | " + " | ".join(cells) + " |", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
