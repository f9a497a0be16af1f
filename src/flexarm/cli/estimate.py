"""``flexarm estimate``: the payload estimated offline from a run log."""

from __future__ import annotations

import json
import math
import warnings
from pathlib import Path

from ..errors import FlexarmValueError
from ..names import ESTIMATOR_METHODS, estimator_label
from .common import json_ready, quantity
from .staging import check_outputs, commit, stage

__all__ = ["add_estimate_command", "cmd_estimate"]


def _release_rule(settings: dict) -> str:
    """The release rule of an estimator (its :func:`~flexarm.analysis.run_log.estimator_settings`)
    in words."""
    method = settings.get("method", "?")
    words = estimator_label(method)
    if "start" in settings:
        words += f", motion starting at {settings['start']:g} s"
    after = settings.get("release_after")
    uncertainty = settings.get("max_uncertainty")
    gated = isinstance(uncertainty, float) and uncertainty > 0
    if settings.get("release") == "time" and after is not None and gated:
        words += (f", released once its standard deviation is within {100 * uncertainty:g} %, "
                  f"no earlier than {after:g} s after the start")
        gated = False
    elif settings.get("release") == "time" and after is not None:
        words += f", released {after:g} s after the start"
    elif settings.get("release") == "consistent" and after is not None:
        words += f", released once consistent, no earlier than {after:g} s after the start"
        if "max_time" in settings:
            words += f" and at the latest {settings['max_time']:g} s after it"
    if gated:
        words += f", if its standard deviation is within {100 * uncertainty:g} %"
    refine = settings.get("refine_to")
    if isinstance(refine, float) and refine > 0:
        words += (f"; then refined once within {100 * refine:g} % (or "
                  f"{settings.get('max_time', math.nan):g} s after the start)")
    return words


def _trace_lines(outcome, rows: int = 25) -> list[str]:
    """The running-estimate trace as a short table (every k-th sample and the last)."""
    count = outcome.t.size
    if count == 0:
        return ["running estimate: no sample at or after the motion's start"]
    every = max(1, math.ceil(count / rows))
    picked = list(range(0, count, every))
    if picked[-1] != count - 1:
        picked.append(count - 1)
    note = ("every sample" if every == 1 else
            f"one sample in {every}, and the last; --json has all {count}")
    lines = [f"running estimate ({note}):", f"  {'t [s]':>9s}  {'estimate [g]':>12s}"]
    for k in picked:
        value = outcome.running[k]
        text = f"{value * 1e3:12.4f}" if math.isfinite(value) else f"{'-':>12s}"
        lines.append(f"  {outcome.t[k]:9.4f}  {text}")
    return lines


def cmd_estimate(args) -> int:
    from ..analysis.run_log import (estimate_figure, estimate_from_log, estimator_settings,
                                   offline_estimator, read_run_log)
    from ..model.presets import load_arm

    json_path, plot, _ = check_outputs(args)
    arm = load_arm(args.arm)
    options = {}
    if args.start is not None:
        options["start"] = quantity(args.start, "s", "--start")
    if args.release_after is not None:
        options["release_after"] = quantity(args.release_after, "s", "--release-after")
        if options["release_after"] <= 0:
            raise FlexarmValueError(f"--release-after: expected a time > 0, got {args.release_after!r}")
    estimator, period = offline_estimator(arm, estimator=args.estimator, **options)
    settings = estimator_settings(estimator)
    start = settings.get("start")
    log = read_run_log(args.log, estimator.n, period=period)   # the angles it measures
    logged_arm = log.metadata.get("arm")
    if isinstance(logged_arm, str) and logged_arm != arm.name:
        warnings.warn(f"{args.log}: the log's metadata names the arm {logged_arm!r}; "
                      f"estimating for {arm.name!r}", stacklevel=1)
    if start is not None and log.t[0] > start + 0.5 * period:
        warnings.warn(f"{args.log}: the log starts at {log.t[0]:g} s, after the motion's start "
                      f"{start:g} s (--start): the estimator misses the start of the motion",
                      stacklevel=1)
    outcome = estimate_from_log(estimator, log)
    print(f"{'arm':16s} {arm.name}")
    print(f"{'log':16s} {args.log} ({len(log)} samples every {period:g} s, "
          f"t = {log.t[0]:g} … {log.t[-1]:g} s)")
    print(f"{'estimator':16s} {_release_rule(settings)}")
    if outcome.status == "released":
        print(f"{'estimate':16s} {outcome.estimate * 1e3:.4f} g ({outcome.estimate!r} kg)")
        if outcome.refined_at is None:
            print(f"{'released at':16s} {outcome.released_at:g} s (after {outcome.samples} samples)")
        else:
            print(f"{'released at':16s} {outcome.released_at:g} s")
            print(f"{'refined at':16s} {outcome.refined_at:g} s (after {outcome.samples} samples)")
    elif outcome.status == "rejected":
        print(f"{'estimate':16s} none: rejected at {outcome.rejected_at:g} s, {outcome.rejected}")
    else:
        print(f"{'estimate':16s} none: the log ends at {log.t[-1]:g} s, before the estimator "
              "released or rejected an estimate")
    logged = log.metadata.get("payload_estimate_kg")
    if isinstance(logged, float) and outcome.estimate is not None:
        print(f"{'run estimate':16s} {logged!r} kg (from the log's metadata; relative difference "
              f"{outcome.estimate / logged - 1:.3g})")
    print("\n".join(_trace_lines(outcome)))
    report = {
        "arm": arm.name, "log": str(args.log), "samples": len(log), "period_s": period,
        "estimator": settings, "status": outcome.status,
        "estimate_kg": outcome.estimate,
        "estimate_g": None if outcome.estimate is None else outcome.estimate * 1e3,
        "released_at_s": outcome.released_at, "refined_at_s": outcome.refined_at,
        "rejected_at_s": outcome.rejected_at,
        "rejected": outcome.rejected, "samples_used": outcome.samples,
        "trace": {"t_s": outcome.t.tolist(), "running_estimate_kg": outcome.running.tolist()},
    }
    staged: list[tuple[Path, Path, str]] = []
    if plot is not None:
        true_mass = log.metadata.get("tip_mass_kg")
        mass_range = settings.get("mass_range")
        if mass_range is not None:   # as the trace: tip masses of the logged arm
            offset = estimator.tip_offset
            mass_range = (max(mass_range[0] + offset, 0.0), mass_range[1] + offset)
        method = settings.get("method", "")
        fig = estimate_figure(outcome, start=start,
                              mass_range=None if mass_range is None else tuple(mass_range),
                              true_mass=true_mass if isinstance(true_mass, float) else None,
                              title=f"{arm.name} arm: {estimator_label(method)} "
                                    f"estimate from {Path(args.log).name}")
        staged.append((stage(plot, "--plot", lambda tmp: fig.savefig(tmp, dpi=110)), plot, "--plot"))
    commit(json_path, json.dumps(json_ready(report), indent=2) + "\n", staged)
    return 0


def add_estimate_command(sub):
    """Add ``flexarm estimate`` to the ``flexarm`` subparsers ``sub``; returns its parser."""
    est = sub.add_parser("estimate", help="estimate the payload offline from a run log")
    est.add_argument("arm", help="preset name (single-mass, two-mass) or arm file (.toml)")
    est.add_argument("log", help="run log (.csv or .parquet), e.g. from simulate --log")
    est.add_argument("--estimator", choices=ESTIMATOR_METHODS,
                     help="estimator of 5.1 (default: the adaptive controller's for the arm)")
    est.add_argument("--start", help="time the motion starts, with its unit (e.g. 0.1s); default: the "
                     "controller's (0.1 s)")
    est.add_argument("--release-after", help="earliest release after the start (e.g. 150ms); "
                     "default: the controller's (0.05 s on the minimum-phase scheme, 0.15 s on "
                     "the general one)")
    est.add_argument("--json", help="write the estimate and its trace to this JSON file")
    est.add_argument("--plot", help="write a figure of the running estimate to this PNG file")
    est.set_defaults(func=cmd_estimate)
    return est
