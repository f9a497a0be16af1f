"""Bit-identical results whatever the BLAS thread count (issue 16, item 2).

With the default quantised encoder a last-bit difference in a design grows into
micro-radians, so a design that depends on how BLAS splits its sums makes the results
depend on ``OPENBLAS_NUM_THREADS``. Each case runs in fresh interpreters with one and
with two BLAS threads and compares hashes of the design and of the run."""

import os
import subprocess
import sys
import textwrap

import pytest

SCRIPT = textwrap.dedent("""
    import hashlib, flexarm
    arm = flexarm.load_arm("two-mass")
    ctrl = flexarm.build_controller(arm, "adaptive")
    r = flexarm.simulate(arm.with_tip_mass(0.133), ctrl, seed=0)
    print(hashlib.sha256(ctrl.design_array.tobytes()).hexdigest(),
          hashlib.sha256(r.current_command.tobytes()).hexdigest(),
          hashlib.sha256(r.mass_angles.tobytes()).hexdigest())
""")


def _run(threads: str, *, limit: bool = True) -> str:
    env = dict(os.environ, OPENBLAS_NUM_THREADS=threads, OMP_NUM_THREADS=threads)
    script = SCRIPT if limit else SCRIPT.replace(
        "import hashlib, flexarm",
        "import hashlib, flexarm, flexarm.determinism as d\n"
        "d._limits = lambda: __import__('contextlib').nullcontext()")
    done = subprocess.run([sys.executable, "-c", script], env=env, capture_output=True,
                          text=True, timeout=600, check=True)
    return done.stdout.strip()


@pytest.mark.slow
def test_designs_and_runs_are_bit_identical_with_one_or_two_blas_threads():
    assert _run("1") == _run("2")


@pytest.mark.slow
def test_without_the_pin_two_threads_change_the_design():
    """The check above can fail: the same script with the pin disabled differs."""
    assert _run("1", limit=False).split()[0] != _run("2", limit=False).split()[0]
