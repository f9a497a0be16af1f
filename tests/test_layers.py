"""The package's layers point one way: model → control/adapt → sim → analysis → report → cli.

The checks:

- the code that runs on an arm's PC (``flexarm.model``, ``flexarm.control``,
  ``flexarm.adapt``) imports none of the analysis stack (dask, pandas, pyarrow,
  matplotlib) — checked in a fresh interpreter, since any earlier test may have
  imported them — nor, at run time, any flexarm module of a higher layer;
- every module under ``src/flexarm`` imports (at module level or inside a function:
  both are read from the source with :mod:`ast`) only from its own layer or a lower one.

Known violations are strict xfails naming the file (``KNOWN_*`` below): once fixed,
the test XPASSes, fails, and the entry must be removed.

The layers, lowest first (:data:`LAYERS`)::

    0 base         flexarm.errors, flexarm.units, flexarm.outputs, flexarm.jit, flexarm.lazy,
                   flexarm.determinism, flexarm.version, flexarm.names, flexarm.conventions,
                   flexarm.extras
    1 model        flexarm.model.*
    2 control      flexarm.control.*, flexarm.adapt.*
    3 sim          flexarm.sim.*
    4 analysis     flexarm.analysis.*, flexarm.experiments.*, flexarm.hardware.* but its cli
                   (the real-time runner and the virtual arm: they run the simulator's plant
                   and write run logs), flexarm.identify.* (the fit of an arm to run logs)
    5 report       flexarm.report.*
    6 cli          flexarm.cli, flexarm.__main__ (``python -m flexarm``), flexarm.hardware.cli
                   (``flexarm run`` and ``flexarm virtual-arm``), flexarm.identify.cli
                   (``flexarm identify`` and ``flexarm validate``), and the package itself
                   (flexarm/__init__.py, the public facade, which re-exports from every layer)

A module that is not in the table fails :func:`test_every_module_has_a_layer`: place a
new module deliberately.
"""

from __future__ import annotations

import ast
import json
import subprocess
import sys
from pathlib import Path

import pytest

SRC = Path(__file__).resolve().parents[1] / "src"
PACKAGE = SRC / "flexarm"

#: Layer of each top-level part of ``flexarm`` ("" is the package itself); a dotted entry
#: places a module of a part apart from the rest of it (the longest entry that holds a
#: module gives its layer).
LAYERS = {
    "errors": 0, "units": 0, "outputs": 0, "jit": 0, "lazy": 0, "determinism": 0, "version": 0,
    "names": 0, "conventions": 0, "extras": 0,
    "model": 1,
    "control": 2, "adapt": 2,
    "sim": 3,
    "analysis": 4, "experiments": 4, "hardware": 4, "identify": 4,
    "report": 5,
    "cli": 6, "__main__": 6, "": 6, "hardware.cli": 6, "identify.cli": 6,
}
LAYER_NAMES = ["base", "model", "control/adapt", "sim", "analysis/experiments", "report", "cli"]

#: What the arm's PC runs.
ARM_SIDE = ("flexarm.model", "flexarm.control", "flexarm.adapt")
#: Not on the arm's PC: the analysis, storage and plotting stack.
HEAVY = ("dask", "distributed", "pandas", "pyarrow", "matplotlib")

#: Known violations in modules this change could not edit (another rewrite in progress):
#: module -> reason. Each makes its test an xfail(strict=True): fix the module, then
#: remove its entry here.
KNOWN_LAYER_VIOLATIONS: dict[str, str] = {}

#: Heavy modules the arm-side import still loads, and why (strict xfails: when one is
#: fixed its test passes, fails as XPASS, and its entry must go). Both come from
#: third-party packages the arm-side layers import at module level.
KNOWN_HEAVY_IMPORTS = {
    "matplotlib": "python-control imports matplotlib.pyplot on `import control` "
                  "(control/timeplot.py); `import control` is at module level in "
                  "src/flexarm/model/arm.py, src/flexarm/control/{motor_loop,minimum_phase,"
                  "motor_inverse,optimal_filter,feedforward,discrete,feedback}.py and "
                  "src/flexarm/adapt/retune.py",
}

#: Why the arm-side import still loads flexarm modules above control/adapt (strict xfail;
#: "" once fixed).
KNOWN_HIGHER_LAYER_IMPORTS = ""


# -- which module is in which layer --------------------------------------------------------
def _modules() -> dict[str, Path]:
    """``{dotted name: path}`` of every module under src/flexarm."""
    modules = {}
    for path in sorted(PACKAGE.rglob("*.py")):
        parts = list(path.relative_to(SRC).with_suffix("").parts)
        if parts[-1] == "__init__":
            parts = parts[:-1]
        modules[".".join(parts)] = path
    return modules


MODULES = _modules()


def layer_of(module: str) -> int | None:
    """Layer of a ``flexarm`` module (``None`` for anything outside flexarm)."""
    parts = module.split(".")
    if parts[0] != "flexarm":
        return None
    for depth in range(len(parts) - 1, 0, -1):
        layer = LAYERS.get(".".join(parts[1:depth + 1]))
        if layer is not None:
            return layer
    return LAYERS.get("") if len(parts) == 1 else None


def imported_modules(name: str, path: Path) -> list[tuple[int, str]]:
    """``(line, module)`` of every flexarm module that ``name`` imports, anywhere in it."""
    is_package = path.name == "__init__.py"
    package = name.split(".") if is_package else name.split(".")[:-1]
    found = []
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"), filename=str(path))):
        if isinstance(node, ast.Import):
            found.extend((node.lineno, alias.name) for alias in node.names)
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package[:len(package) - node.level + 1]
                module = ".".join(base + ([node.module] if node.module else []))
            else:
                module = node.module or ""
            for alias in node.names:  # `from . import x` imports the module x if there is one
                sub = f"{module}.{alias.name}"
                found.append((node.lineno, sub if sub in MODULES else module))
    return [(line, module) for line, module in found if module.split(".")[0] == "flexarm"]


def layer_violations(name: str) -> list[str]:
    own = layer_of(name)
    return [f"{MODULES[name].relative_to(SRC.parent)}:{line}: {name} ({LAYER_NAMES[own]}) imports "
            f"{module} ({LAYER_NAMES[layer_of(module)]})"
            for line, module in imported_modules(name, MODULES[name])
            if layer_of(module) is not None and layer_of(module) > own]


def _layer_case(name: str):
    reason = KNOWN_LAYER_VIOLATIONS.get(name)
    marks = [pytest.mark.xfail(strict=True, reason=reason)] if reason else []
    return pytest.param(name, marks=marks, id=name)


# -- the tests -------------------------------------------------------------------------------
def test_every_module_has_a_layer():
    unplaced = [name for name in MODULES if layer_of(name) is None]
    assert not unplaced, f"add these modules to LAYERS in {Path(__file__).name}: {unplaced}"


def test_the_layer_checker_sees_relative_lazy_and_package_imports(tmp_path):
    # the checker itself: a lazy relative import upwards is found, a downward one is not
    source = tmp_path / "probe.py"
    source.write_text("from ..errors import describe\n"
                      "def f():\n    from ..sim.plant import Plant\n"
                      "    from .. import cli\n    import flexarm\n")
    found = dict((module, line) for line, module in imported_modules("flexarm.control.probe", source))
    assert found == {"flexarm.errors": 1, "flexarm.sim.plant": 3, "flexarm.cli": 4, "flexarm": 5}
    assert [layer_of(m) for m in found] == [0, 3, 6, 6]
    # a dotted entry of LAYERS places one module apart from its part
    assert [layer_of(m) for m in ("flexarm.hardware.runner", "flexarm.hardware.cli",
                                  "flexarm.hardware", "flexarm.nothing")] == [4, 6, 4, None]


@pytest.mark.parametrize("name", [_layer_case(name) for name in MODULES if layer_of(name) is not None])
def test_module_imports_only_from_its_layer_or_below(name):
    violations = layer_violations(name)
    assert not violations, "\n".join(violations)


def _arm_side_imports() -> list[str]:
    """What a fresh interpreter holds after importing the arm-side packages."""
    code = (f"import json, sys\nimport {', '.join(ARM_SIDE)}\n"
            "print(json.dumps(sorted(sys.modules)))")
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          timeout=300, check=False)
    assert done.returncode == 0, done.stderr[-2000:]
    return json.loads(done.stdout.strip().splitlines()[-1])


@pytest.fixture(scope="module")
def arm_side_modules() -> list[str]:
    return _arm_side_imports()


def _heavy_case(module: str):
    reason = KNOWN_HEAVY_IMPORTS.get(module)
    marks = [pytest.mark.xfail(strict=True, reason=reason)] if reason else []
    return pytest.param(module, marks=marks, id=module)


@pytest.mark.parametrize("heavy", [_heavy_case(module) for module in HEAVY])
def test_arm_side_code_imports_none_of_the_analysis_stack(arm_side_modules, heavy):
    loaded = sorted(m for m in arm_side_modules if m == heavy or m.startswith(heavy + "."))
    assert not loaded, f"`import {', '.join(ARM_SIDE)}` loads {heavy} ({len(loaded)} modules)"



@pytest.mark.xfail(bool(KNOWN_HIGHER_LAYER_IMPORTS), strict=True,
                   reason=KNOWN_HIGHER_LAYER_IMPORTS or "no known violation")
def test_arm_side_imports_load_no_module_of_a_higher_layer(arm_side_modules):
    # the static check above, at run time: importing a package runs flexarm/__init__.py too
    top = max(layer_of(name) for name in ARM_SIDE)
    higher = [m for m in arm_side_modules
              if m.split(".")[0] == "flexarm" and m != "flexarm" and (layer_of(m) or 0) > top]
    assert not higher, f"`import {', '.join(ARM_SIDE)}` loads {higher}"
