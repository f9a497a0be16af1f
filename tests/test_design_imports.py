"""What ``flexarm design`` imports (issue 12: its start-up, docs/performance.md (f)).

The command imports only what the design uses: not the batch runner of ``flexarm sweep``
and ``flexarm compare`` (their parsers are added only when the command line needs them,
:func:`flexarm.cli._parser`), not the simulator, the report figures or the data stack
(pandas, pyarrow, dask's distributed scheduler, tqdm). Checked in a fresh interpreter —
any earlier test may have imported them — by the names in ``sys.modules`` after
``flexarm.cli.main([...])``; never by its wall time (that goes in
benchmarks/design_startup.py).

matplotlib.pyplot is a known exception (strict xfail): python-control imports it on
``import control`` (control/timeplot.py, freqplot.py, ...: module level), and the design
uses python-control (``lqr``, the inner loop's transfer functions, ``step_response``).
"""

import json
import subprocess
import sys

import pytest

from flexarm.cli import _OWN_COMMANDS, _parser

#: Loaded by the command line below, then ``sys.modules`` printed as JSON.
PROBE = r"""
import contextlib, io, json, sys
from flexarm.cli import main
with contextlib.redirect_stdout(io.StringIO()):
    status = main(sys.argv[1:])
print(json.dumps({"status": status, "modules": sorted(sys.modules)}))
"""

#: Not used by ``flexarm design`` without ``--plot``.
UNUSED = ("flexarm.analysis.sweep", "flexarm.analysis.batch", "flexarm.analysis.compare",
          "flexarm.sim", "flexarm.report", "pandas", "pyarrow", "distributed", "tqdm")

PYTHON_CONTROL = ("python-control imports matplotlib.pyplot on `import control` (module level "
                  "in control/timeplot.py, ctrlplot.py, freqplot.py, ...), and the design uses "
                  "python-control (lqr, the inner loop's transfer functions, step_response)")


def _modules_after(argv: list[str]) -> list[str]:
    done = subprocess.run([sys.executable, "-c", PROBE, *argv], capture_output=True, text=True,
                          timeout=300, check=False)
    assert done.returncode == 0, done.stderr[-2000:]
    out = json.loads(done.stdout.strip().splitlines()[-1])
    assert out["status"] == 0, out
    return out["modules"]


def _loaded(modules: list[str], name: str) -> list[str]:
    return [m for m in modules if m == name or m.startswith(name + ".")]


@pytest.fixture(scope="module", params=["two-mass", "single-mass"])
def design_modules(request) -> list[str]:
    """``sys.modules`` after ``flexarm design PRESET`` (the general and the minimum-phase
    scheme)."""
    return _modules_after(["design", request.param])


@pytest.mark.parametrize("name", UNUSED)
def test_design_does_not_import_what_it_does_not_use(design_modules, name):
    assert "flexarm.control.design" in design_modules    # the probe ran the design
    assert not _loaded(design_modules, name), f"`flexarm design` imports {name}"


@pytest.mark.xfail(strict=True, reason=PYTHON_CONTROL)
def test_design_without_plot_does_not_import_pyplot(design_modules):
    assert "matplotlib.pyplot" not in design_modules


def test_the_probe_sees_a_command_that_imports_the_batch_runner():
    # the check above can fail: `flexarm sweep --help` loads the sweep module and the
    # batch runner (its parser is built from them)
    modules = _modules_after(["sweep", "--help"])
    assert _loaded(modules, "flexarm.analysis.sweep") and _loaded(modules, "flexarm.analysis.batch")


def _choices(parser) -> set[str]:
    return set(parser._subparsers._group_actions[0].choices)


def test_own_commands_are_the_commands_cli_defines():
    # a command added to flexarm/cli/ without _OWN_COMMANDS would still parse (the full
    # parser), but a new command there must be listed to keep the light parser complete
    others = {"sweep", "compare", "run", "virtual-arm", "identify",
              "validate"}   # registered by other packages
    assert _choices(_parser("design")) == _OWN_COMMANDS
    assert _choices(_parser(None)) == _OWN_COMMANDS | others
    for word in ("sweep", "compare", "run", "--help", "--version", "desing"):
        assert _choices(_parser(word)) == _OWN_COMMANDS | others


#: Loaded by the command line below, then the compiled blocks numba has loaded printed.
KERNELS = r"""
import contextlib, io, json, sys
import numba.core.dispatcher
from flexarm.cli import main
with contextlib.redirect_stdout(io.StringIO()):
    status = main(sys.argv[1:])
loaded = sorted({f"{m.__name__}.{name}" for m in list(sys.modules.values())
                 if getattr(m, "__name__", "").startswith("flexarm")
                 for name, value in vars(m).items()
                 if isinstance(value, numba.core.dispatcher.Dispatcher) and value.signatures})
print(json.dumps({"status": status, "loaded": loaded}))
"""


@pytest.mark.parametrize("argv", [["design", "two-mass"],
                                  ["design", "examples/distributed-beam.toml"],
                                  ["simulate", "single-mass"]])
def test_a_design_loads_no_compiled_block(argv):
    """``flexarm design`` builds controllers — their resets run interpreted
    (:func:`flexarm.jit.interpreted`) — and never steps one, so numba's machine code is
    never loaded (0.2 s the first time in a process); ``flexarm simulate`` does load it
    (the check can fail)."""
    done = subprocess.run([sys.executable, "-c", KERNELS, *argv], capture_output=True,
                          text=True, timeout=300, check=False)
    assert done.returncode == 0, done.stderr[-2000:]
    out = json.loads(done.stdout.strip().splitlines()[-1])
    assert out["status"] == 0
    if argv[0] == "design":
        assert out["loaded"] == []
    else:
        assert "flexarm.sim.simulate._loop" in out["loaded"]


def test_interpreted_resets_give_the_compiled_resets_values():
    """Each block reset interpreted leaves its state as the compiled reset does, to the
    bit (NaNs where they are), from a state filled with other values; the blocks called
    inside (the guard's offsets, ``part``) are interpreted too."""
    import numpy as np

    import flexarm
    from flexarm.adapt.payload_estimator import estimator_reset
    from flexarm.adapt.supervisor import supervisor_reset
    from flexarm.control.guard import guard_reset
    from flexarm.control.motor_loop import motor_loop_reset
    from flexarm.jit import interpreted

    ctrl = flexarm.build_controller(flexarm.load_arm("two-mass"), "adaptive")
    rng = np.random.default_rng(0)
    cases = [(estimator_reset, (ctrl.estimator.state,)),
             (supervisor_reset, (ctrl.supervisor.state,)),
             (guard_reset, (ctrl.guard.parameters, ctrl.guard.state)),
             (motor_loop_reset, (ctrl.motor_loop.state,))]
    for block, arguments in cases:
        *fixed, state = arguments
        header = int(state[0]) if block is estimator_reset else 0
        dirty = state.copy()
        dirty[header:] = rng.normal(size=dirty.size - header)
        compiled, plain = dirty.copy(), dirty.copy()
        block(*fixed, compiled)
        interpreted(block)(*fixed, plain)
        assert not np.array_equal(compiled, dirty, equal_nan=True)
        assert np.array_equal(compiled.view(np.int64), plain.view(np.int64)), block
