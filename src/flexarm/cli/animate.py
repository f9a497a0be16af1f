"""``flexarm animate``: the arm seen from above, moving, from a run log (a GIF or MP4;
:mod:`flexarm.report.animate`)."""

from __future__ import annotations

from pathlib import Path

from ..conventions import DEFAULT_FPS
from ..errors import FlexarmValueError
from ..outputs import check_destination
from .staging import commit, stage

__all__ = ["add_animate_command", "cmd_animate", "add_animate_options"]


def add_animate_options(parser, *, out: str) -> None:
    """``--fps`` and ``--speed`` of an animation (``flexarm animate``, ``simulate
    --animate``); ``out`` names the option of the file, for the help."""
    parser.add_argument("--fps", help=f"frames per second of {out} (default {DEFAULT_FPS})")
    parser.add_argument("--speed",
                        help="playback speed: seconds of the run per second of animation "
                             "(default 1: real time; 2: twice as fast)")


def animate_options(args) -> dict:
    """``fps`` and ``speed`` of the command line, checked (numbers > 0)."""
    from ..report.animate import frame_times

    fps = DEFAULT_FPS if args.fps is None else args.fps
    speed = 1.0 if args.speed is None else args.speed
    frame_times([0.0, 0.0], fps=fps, speed=speed)   # the animation's checks, before any work
    return {"fps": float(fps), "speed": float(speed)}


def write_staged(motion, path: Path, field: str, options: dict):
    """The animation of ``motion`` written to a temporary file beside ``path``: the
    ``(temporary, destination, field)`` :func:`~flexarm.cli.staging.commit` moves."""
    from ..report.animate import write_animation

    return (stage(path, field, lambda tmp: write_animation(motion, tmp, **options)), path, field)


def cmd_animate(args) -> int:
    """Handler of ``flexarm animate``: the destination (suffix, ffmpeg for MP4, folder),
    ``--fps`` and ``--speed`` are checked before the log is read."""
    from ..analysis.run_log import read_run_log
    from ..model.presets import load_arm
    from ..report.animate import ArmMotion, check_animation_out
    from .common import quantity

    out = check_destination(check_animation_out(args.out), "--out")
    options = animate_options(args)
    arm = load_arm(args.arm)
    payload = None
    if args.payload is not None:
        payload = quantity(args.payload, "kg", "--payload")
        if payload <= 0:
            raise FlexarmValueError(f"--payload: expected a mass > 0, got {args.payload!r}")
    motion = ArmMotion.from_log(arm, read_run_log(args.log, arm.n), tip_mass=payload)
    motion.positions()   # an arm without radii: one line, before any frame
    commit(None, "", [write_staged(motion, out, "--out", options)])
    print(f"wrote {out}")
    return 0


def add_animate_command(sub):
    """Add ``flexarm animate`` to the ``flexarm`` subparsers ``sub``; returns its parser."""
    ani = sub.add_parser("animate", help="the arm seen from above, moving (beam, tip reference, "
                                         "payload, current), from a run log: a GIF or MP4")
    ani.add_argument("arm", help="preset name (single-mass, two-mass) or arm file (.toml)")
    ani.add_argument("log", help="run log (.csv or .parquet, docs/run-logs.md) with one mass "
                                 "column per mass of the arm")
    ani.add_argument("--out", required=True, help="the animation to write: .gif, or .mp4 "
                                                  "(needs ffmpeg)")
    ani.add_argument("--payload", help="tip mass of the run, payload included, with its unit "
                     "(drawn to scale); default: the log's (a Parquet log's metadata), else the "
                     "arm's nominal tip mass")
    add_animate_options(ani, out="--out")
    ani.set_defaults(func=cmd_animate)
    return ani
