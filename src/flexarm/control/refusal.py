"""Why no stable design was found, and what to change: the diagnosis of a refusal.

Step 8 of :func:`~flexarm.control.design.build_controller` (``checked``) refuses a design
whose loop that runs is unstable on the nominal arm, raising
:class:`UnstableDesignError`. Before the user sees it, :func:`diagnosed` tries the
changes that could help — each one a new design of the same request with one option (or
the arm's beam damping) changed — and the message names only those with which the
design then succeeded (:class:`Remedy`; ``error.remedies`` holds them, to be applied
with :meth:`Remedy.apply`). The candidates, in this order:

- the **default of an option asked for** — ``feedback="auto"`` (the LQR re-tuned on the
  loop that runs) instead of ``"lqr"`` or given gains ``Λ``; the paper's tip PD (27)
  instead of a given ``pd`` — and if it helps, that option is named as the cause;
- a feedback of lower bandwidth (``input_weight`` R2 of (13) ten times larger), one
  design mode fewer or more (``design_modes``), a tip PD of half the gain ``Kp``
  (minimum-phase scheme, (27));
- only if none of those helps and the beam is **undamped** (``[beam] damping = 0``):
  structural damping. No inner loop stabilises an undamped lumped beam with modes up to
  and past the sampling rate (docs/distributed-beams.md); the smallest modal damping
  ratio with which the design succeeds is found by bisection on this arm
  (:func:`smallest_damping`), checked, and the missing damping named as the cause.

- the **inner loop designed for the motor** (``motor_loop="designed"``,
  :func:`~flexarm.control.motor_loop_design.motor_loop_for`, 0.1 s) when the design used
  the paper's loop (on the undamped beams it does not help,
  benchmarks/undamped_inner_loop.py).

The diagnosis costs a few designs: about 11 on an undamped beam (5-9 s at 10-40 lumps
on the shared 2-core machine), 1-4 otherwise; paid only when the design is refused.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from types import MappingProxyType

from ..errors import DesignError

__all__ = ["Remedy", "UnstableDesignError", "diagnosed", "smallest_damping",
           "DAMPING_SEARCH_MAX", "DAMPING_SIGNIFICANT_DIGITS"]

#: The largest modal damping ratio the search for a sufficient damping tries (5 %: more
#: than any metal beam has; if the design still fails there, damping is not the cause).
DAMPING_SEARCH_MAX = 0.05
#: The damping ratio proposed is rounded up to this many significant digits (then checked).
DAMPING_SIGNIFICANT_DIGITS = 2
#: Geometric bisection steps of :func:`smallest_damping` within its decade: 5 steps leave
#: a bracket of a factor ``10^(1/32)`` = 1.075.
_DAMPING_STEPS = 5


@dataclass(frozen=True)
class Remedy:
    """A change with which the refused design succeeded.

    Attributes
    ----------
    text
        What to set, for the message (names the option or arm-file field and the value).
    changes
        The :func:`~flexarm.control.design.build_controller` arguments that replace the
        request's (``"arm"`` for an arm with another beam damping).
    slowest_pole
        Real part [1/s] of the slowest pole of the loop that runs with the change.
    """

    text: str
    changes: Mapping[str, object] = field(default_factory=dict)
    slowest_pole: float = math.nan

    def __post_init__(self) -> None:
        object.__setattr__(self, "changes", MappingProxyType(dict(self.changes)))

    def apply(self, arguments: Mapping[str, object]) -> dict:
        """``arguments`` (of :func:`~flexarm.control.design.build_controller`, ``arm``
        included) with this change made."""
        return {**arguments, **self.changes}


class UnstableDesignError(DesignError):
    """The loop that runs of a design is unstable on the nominal arm (step 8).

    Attributes
    ----------
    controller
        The refused controller (its arm, options and gains).
    refusal
        The message without the advice: what is unstable, its slowest poles.
    remedies
        The :class:`Remedy` list :func:`diagnosed` checked to help (empty until then).
    """

    def __init__(self, refusal: str, *, controller=None, remedies=(), advice: str = ""):
        super().__init__(f"{refusal} {advice}".strip())
        self.refusal = refusal
        self.controller = controller
        self.remedies = tuple(remedies)


def _slowest(controller) -> float:
    from .design import running_loop_poles

    return float(running_loop_poles(controller).real.max())


def _try(design: Callable[[dict], object], arguments: dict) -> float | None:
    """The slowest pole of the design of ``arguments``, or ``None`` if it is refused."""
    try:
        return _slowest(design(arguments))
    except DesignError:
        return None


def _with_damping(arm, damping: float):
    return dataclasses.replace(arm, beam=dataclasses.replace(arm.beam, damping=damping))


def _round_up(value: float, digits: int) -> float:
    scale = 10.0 ** (math.floor(math.log10(value)) - digits + 1)
    return math.ceil(value / scale * (1 - 1e-12)) * scale


def smallest_damping(design: Callable[[dict], object], arguments: dict, *,
                     maximum: float = DAMPING_SEARCH_MAX) -> tuple[float, float] | None:
    """``(ζ, slowest pole)``: about the smallest modal damping ratio of the beam of
    ``arguments["arm"]`` with which ``design`` succeeds (rounded up to
    :data:`DAMPING_SIGNIFICANT_DIGITS` digits, and checked), with the slowest pole [1/s]
    of the loop that runs there; ``None`` if it fails up to ``maximum``.

    Decades ``1e-4, 1e-3, …`` up to ``maximum`` bracket it, then a geometric bisection
    (:data:`_DAMPING_STEPS` steps) narrows the bracket to a factor 1.075. The design
    is assumed to succeed for every damping above the smallest (more damping moves the
    troublesome poles left by ``−ζω``, docs/distributed-beams.md).
    """
    arm = arguments["arm"]

    def trial(damping: float):
        return _try(design, {**arguments, "arm": _with_damping(arm, damping)})

    low, high, pole = 0.0, None, None
    for damping in (1e-4, 1e-3, 1e-2, maximum):
        pole = trial(damping)
        if pole is not None:
            high = damping
            break
        low = damping
    if high is None:
        return None
    low = low or high / 10.0   # 1e-4 already works: its tenth, unchecked, as the lower end
    for _ in range(_DAMPING_STEPS):
        middle = math.sqrt(low * high)
        found = trial(middle)
        if found is None:
            low = middle
        else:
            high, pole = middle, found
    proposed = _round_up(high, DAMPING_SIGNIFICANT_DIGITS)
    if proposed != high:
        found = trial(proposed)
        if found is None:   # not monotone after all: keep the value that was checked
            proposed = high
        else:
            pole = found
    return proposed, pole


def _option(arguments: Mapping[str, object], name: str, default=None):
    value = arguments.get(name)
    if value is None:
        value = arguments["arm"].controller_options.get(name)
    return default if value is None else value


def _percent(ratio: float) -> str:
    return f"{ratio * 100:.2g} %"


def _candidates(error: UnstableDesignError, arguments: dict):
    """``(text, changes)`` of each change worth trying, the cause-revealing ones first."""
    from .general import GeneralController

    from .motor_loop import PAPER_MOTOR_LOOP

    controller = error.controller
    if controller.motor_loop.design == PAPER_MOTOR_LOOP:
        yield ("motor_loop",
               "the inner loop designed for this arm's motor: motor_loop=\"designed\" "
               "(argument or [controller] motor_loop) instead of the paper's",
               {"motor_loop": "designed"})
    if isinstance(controller, GeneralController):
        feedback = _option(arguments, "feedback", "auto")
        if not (isinstance(feedback, str) and feedback in ("auto", "sampled")):
            given = "the given gains" if not isinstance(feedback, str) else f"feedback={feedback!r}"
            yield ("feedback",
                   f"the default feedback=\"auto\" (the LQR re-tuned on the loop that runs) "
                   f"instead of {given} (argument or the arm file's [controller] feedback)",
                   {"feedback": "auto"})
        weight = float(_option(arguments, "input_weight", 1.0))
        yield ("input_weight",
               f"a feedback of lower bandwidth: input_weight={weight * 10:g} (R2 of (13), ten "
               f"times the {weight:g} used; argument or [controller] input_weight)",
               {"input_weight": weight * 10})
        arm = arguments["arm"]
        modes = controller.reduction.modes if controller.reduction is not None else arm.n
        for other in (modes - 1, modes + 1):
            if 1 <= other <= arm.n and other != modes and _option(arguments, "sensor_positions") is None:
                yield ("design_modes",
                       f"design_modes={other} (this design used {modes} of the arm's "
                       f"{arm.n} modes; argument or [controller] design_modes)",
                       {"design_modes": other})
    else:
        pd = controller.pd
        if arguments.get("pd") is not None:
            yield ("pd", "the default tip PD (27) (pd=None) instead of the given one",
                   {"pd": None})
        yield ("pd", f"a tip PD of half the gain: pd=LeadPD(kp={pd.kp / 2:.6g}, td={pd.td:.6g}, "
                     f"tau={pd.tau:.6g}) (Kp of (27) halved)",
               {"pd": dataclasses.replace(pd, kp=pd.kp / 2)})


def diagnosed(error: UnstableDesignError, arguments: dict,
              design: Callable[[dict], object]) -> UnstableDesignError:
    """``error`` with its advice: what is wrong when the cause is known, and the changes
    that were checked to help on this arm (:class:`Remedy`, in ``remedies``).

    Parameters
    ----------
    error
        The refusal of step 8, its ``controller`` set.
    arguments
        The :func:`~flexarm.control.design.build_controller` arguments that were refused.
    design
        The design without diagnosis: ``design(arguments)`` returns the controller or
        raises a :class:`~flexarm.errors.DesignError`.

    Returns
    -------
    UnstableDesignError
        To be raised: the refusal, then ``Cause: …`` if known, then ``Change: …`` (the
        remedies) or, if none of the candidates helped, the ones tried.
    """
    remedies, tried, cause = [], [], ""
    for name, text, changes in _candidates(error, arguments):
        pole = _try(design, {**arguments, **changes})
        if pole is not None:
            remedies.append(Remedy(text, changes, pole))
            if changes.get(name, "") in ("auto", None):  # the default of what was asked for
                cause = f"the {name} asked for (with the default the design succeeds). "
        else:
            tried.append(text.split(" (")[0])
    arm = arguments["arm"]
    if not remedies and arm.beam.damping == 0.0:  # the options are not the cause: the beam?
        found = smallest_damping(design, arguments)
        if found is None:
            tried.append(f"beam damping up to {_percent(DAMPING_SEARCH_MAX)}")
        else:
            damping, pole = found
            cause = (f"the beam has no structural damping ([beam] damping = 0): no inner loop "
                     f"stabilises an undamped lumped beam, whose modes reach past the sampling "
                     f"rate (docs/distributed-beams.md); with damping it works from a modal "
                     f"damping ratio of about {damping:.2g} ({_percent(damping)}) on this arm. ")
            remedies.append(Remedy(
                f"set [beam] damping = {damping:.2g} or more (the modal damping ratio; "
                f"checked: the design succeeds, slowest pole {pole:.3g} 1/s; more damping "
                f"moves it further left)",
                {"arm": _with_damping(arm, damping)}, pole))
    if remedies:
        advice = (("Cause: " + cause if cause else "") + "Change (each checked to give a stable "
                  "design on this arm): " + "; or ".join(r.text for r in remedies))
    else:
        advice = ("No single change tried helped on this arm (tried: " + ", ".join(tried)
                  + "); the loop that runs stays unstable.")
    return UnstableDesignError(error.refusal, controller=error.controller, remedies=remedies,
                               advice=advice)
