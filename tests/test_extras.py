"""Without the analysis extra (pandas, pyarrow, Dask: ``flexarm[analysis]``) the arm-side
code and the simulator work, and the commands that need the extra say in one line what to
install (exit 2).

Each check runs in a fresh interpreter in which those modules cannot be imported, as on a
computer where they are not installed (the tests' own interpreter has them, and may have
imported them already): ``sys.modules[name] = None`` makes ``import name`` raise
``ModuleNotFoundError`` and ``importlib.util.find_spec(name)`` return ``None``, as for a
module that is not there (a ``sys.meta_path`` finder that raises would break libraries
that probe for dask with ``find_spec``).
"""

import json
import subprocess
import sys

import pytest

from flexarm.extras import ANALYSIS_INSTALL, ANALYSIS_MODULES

#: Prepended to every probe: the analysis extra cannot be imported.
BLOCKER = f"""
import sys
for _name in {ANALYSIS_MODULES!r}:
    sys.modules[_name] = None
"""


def _run(code: str, *args: str, cwd=None) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-c", BLOCKER + code, *args], capture_output=True,
                          text=True, timeout=600, check=False, cwd=cwd)


def test_the_blocker_blocks():
    # the checks below can fail: in the probe's interpreter the extra is not importable
    done = _run("import pandas")
    assert done.returncode != 0 and "ModuleNotFoundError: import of pandas halted" in done.stderr
    done = _run("from flexarm.extras import missing_analysis_modules\n"
                "print(missing_analysis_modules())")
    assert done.stdout.strip() == str(list(ANALYSIS_MODULES))


ARM_SIDE = r"""
import json
import numpy as np
import flexarm
from flexarm.extras import missing_analysis_modules

out = {}
for preset in ("single-mass", "two-mass"):
    arm = flexarm.load_arm(preset)
    ctrl = flexarm.build_controller(arm, "adaptive")
    ctrl.reset()
    currents = [ctrl.step(k * ctrl.period, 0.0, np.zeros(arm.n)) for k in range(50)]
    result = flexarm.simulate(arm.with_tip_mass(1.5 * arm.tip_mass), ctrl, seed=0)
    out[preset] = {"steps": len(currents), "finite": bool(np.all(np.isfinite(currents))),
                   "samples": int(result.t.size),
                   "estimate": result.payload_estimate}
loaded = sorted(m for m, module in sys.modules.items() if module is not None
                and m.split(".")[0] in ("pandas", "pyarrow", "dask", "distributed"))
print(json.dumps({"runs": out, "loaded": loaded, "missing": missing_analysis_modules()}))
"""


def test_design_step_and_simulate_work_without_the_analysis_extra():
    done = _run(ARM_SIDE)
    assert done.returncode == 0, done.stderr[-3000:]
    out = json.loads(done.stdout.strip().splitlines()[-1])
    assert out["missing"] == list(ANALYSIS_MODULES) and out["loaded"] == []
    for preset, run in out["runs"].items():
        assert run["steps"] == 50 and run["finite"], preset
        assert run["samples"] > 100, preset
        assert run["estimate"] is not None and run["estimate"] > 0, preset


CLI = r"""
import sys
from flexarm.cli import main
sys.exit(main(sys.argv[1:]))
"""


@pytest.mark.parametrize("argv, what", [
    (["sweep", "single-mass", "--payload", "54g"], "flexarm sweep"),
    (["compare", "single-mass", "--payload", "54g"], "flexarm compare"),
    (["faults", "single-mass"], "this command"),
])
def test_a_command_that_needs_the_extra_says_what_to_install(tmp_path, argv, what):
    done = _run(CLI, *argv, cwd=tmp_path)
    assert done.returncode == 2, done.stderr[-3000:]
    lines = done.stderr.splitlines()
    assert len(lines) == 1, done.stderr
    assert lines[0].startswith(f"flexarm: error: {what} needs the analysis extra (")
    assert lines[0].endswith(f"not installed); install it with: {ANALYSIS_INSTALL}")
    assert list(tmp_path.iterdir()) == []


def test_the_commands_of_the_arm_side_run_without_the_extra(tmp_path):
    done = _run(CLI, "simulate", "single-mass", "--json", "run.json", cwd=tmp_path)
    assert done.returncode == 0, done.stderr[-3000:]
    assert json.loads((tmp_path / "run.json").read_text())["stable"] is True
    done = _run(CLI, "sweep", "--help", cwd=tmp_path)
    assert done.returncode == 0 and "--payload" in done.stdout
