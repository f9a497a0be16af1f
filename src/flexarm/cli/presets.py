"""``flexarm presets``: the preset arms, one line each."""

from __future__ import annotations

from .common import grams

__all__ = ["add_presets_command", "cmd_presets"]


def _preset_description(name: str) -> str:
    """The first sentence of a preset's arm file's opening comment, up to a parenthesis
    (``The single-mass arm of section 6.1``); empty if there is none."""
    from importlib import resources

    from ..model.presets import PRESETS

    try:
        text = (resources.files("flexarm.model.presets") / PRESETS[name]).read_text(encoding="utf-8")
    except (OSError, KeyError):
        return ""
    first = next((line for line in text.splitlines() if line.strip()), "")
    if not first.startswith("#"):
        return ""
    sentence = first.lstrip("# ").split(" (", 1)[0].split(". ", 1)[0].strip().rstrip(".,;")
    return sentence[:1].lower() + sentence[1:]


def cmd_presets(args) -> int:
    from ..model.presets import PRESETS, load_arm

    for name in PRESETS:
        arm = load_arm(name)
        phase = ("minimum phase (scheme 4.1)" if arm.is_minimum_phase()
                 else "non-minimum phase (scheme 4.2)")
        masses = f"{arm.n} mass" + ("" if arm.n == 1 else "es")
        description = _preset_description(name)
        print(f"{name:12s} {masses}, nominal tip mass {grams(arm.tip_mass)}, {phase}"
              + (f": {description}" if description else ""))
    return 0


def add_presets_command(sub):
    """Add ``flexarm presets`` to the ``flexarm`` subparsers ``sub``; returns its parser."""
    pre = sub.add_parser("presets", help="list the preset arms (masses, nominal tip mass, phase)")
    pre.set_defaults(func=cmd_presets)
    return pre
