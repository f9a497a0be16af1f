"""``flexarm reproduce``: the paper's experiments — figures, summary, report."""

from __future__ import annotations

import argparse
import json
import shlex
from pathlib import Path

from ..errors import FlexarmValueError
from ..outputs import check_destination, write_atomic, write_error
from .common import json_ready, progress, seed_number, warn
from .staging import written_files

__all__ = ["add_reproduce_command", "cmd_reproduce", "REPRODUCIBLE", "REPRODUCE_OUTPUTS",
           "MAX_SEEDS"]


REPRODUCIBLE = ("single-mass", "two-mass", "all", "single-move")
#: every file ``reproduce`` writes; those it does not rewrite are removed from --out
REPRODUCE_OUTPUTS = tuple(f"fig{n}.png" for n in range(11, 21)) + ("summary.json", "index.html")
#: ``reproduce --seeds``: at most this many seeds (each is a full set of runs)
MAX_SEEDS = 20


def cmd_reproduce(args) -> int:
    from ..experiments.paper import EXPERIMENTS, judge_outputs
    from ..control.design import build_controller
    from ..model.presets import load_arm
    from ..report.figures import (SINGLE_MASS_CAPTIONS, TWO_MASS_CAPTIONS, feedforward_figure,
                                 motor_tracking_figure, reference_figure, save_figure,
                                 tip_response_figure)
    from ..report.html import write_index

    out = Path(args.out)
    if out.exists() and not out.is_dir():
        raise FlexarmValueError(f"--out: cannot write into {args.out!r}: it is not a folder; "
                                "expected a folder (created if missing)")
    check_destination(out / "summary.json", "--out")
    names = list(EXPERIMENTS) if args.experiment == "all" else [args.experiment]
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise write_error("--out", out, exc) from None
    if args.experiment == "single-move":  # beyond the paper: its own entry and files
        from ..report.single_move import reproduce_single_move

        written = reproduce_single_move(out, seed=args.seed, progress=progress)
        written_files.extend(written)
        print(f"beyond the paper: wrote {', '.join(p.name for p in written)} to {out}")
        return 0
    seeds = list(range(args.seed, args.seed + args.seeds))
    records, claims, figures = [], [], []
    for name in names:
        outputs = [EXPERIMENTS[name](seed=seed, progress=progress) for seed in seeds]
        output = outputs[0]  # the figures show the first seed
        records.extend(r for o in outputs for r in o.records)
        claims.extend(c.as_dict() for c in (output.claims if len(outputs) == 1 else judge_outputs(outputs)))
        if name == "single-mass":
            for figure, caption in SINGLE_MASS_CAPTIONS.items():
                runs = [(run.controller, result) for run, result in output.results if run.figure == figure]
                fig = tip_response_figure(runs, title=f"Fig. {figure}: {caption}")
                save_figure(fig, out / f"fig{figure}.png")
                written_files.append(out / f"fig{figure}.png")
                figures.append((f"fig{figure}.png", f"Figure {figure}: {caption}"))
        if name == "two-mass":
            nominal = load_arm("two-mass")
            feedforward = build_controller(nominal, "nominal").feedforward
            made = {
                15: reference_figure(feedforward, title=f"Fig. 15: {TWO_MASS_CAPTIONS[15]}"),
                16: feedforward_figure(feedforward, tip_mass=nominal.tip_mass,
                                       title=f"Fig. 16: {TWO_MASS_CAPTIONS[16]}"),
                17: tip_response_figure([("adaptive", output.result(17, "adaptive"))],
                                        title=f"Fig. 17: {TWO_MASS_CAPTIONS[17]}"),
                18: motor_tracking_figure(output.result(17, "adaptive"),
                                          title=f"Fig. 18: {TWO_MASS_CAPTIONS[18]}",
                                          literal=_literal_run(output)),
                19: tip_response_figure([("adaptive", output.result(19, "adaptive"))],
                                        title=f"Fig. 19: {TWO_MASS_CAPTIONS[19]}"),
                20: tip_response_figure([("nominal", output.result(20, "nominal"))],
                                        title=f"Fig. 20: {TWO_MASS_CAPTIONS[20]}"),
            }
            for figure, fig in made.items():
                save_figure(fig, out / f"fig{figure}.png")
                written_files.append(out / f"fig{figure}.png")
                figures.append((f"fig{figure}.png", f"Figure {figure}: {TWO_MASS_CAPTIONS[figure]}"))
    summary = json.dumps(json_ready(records), indent=2)
    write_atomic(out / "summary.json", summary + "\n")
    written_files.append(out / "summary.json")
    html_path = out / "index.html"
    write_index(html_path, title="flexarm — reproduction of Feliu, Rattan & Brown (1989), section 6",
                figures=figures, claims=claims, records=records,
                notes=[f"{_seeds_text(seeds)}; the figures show seed {seeds[0]}. Plant: nonlinear motor with stick-slip Coulomb friction, "
                       "3 A amplifier saturation, encoder quantisation and mass-angle sensor noise."],
                command=_command_line(args),
                data_files=[("summary.json", "one run record per simulated run")])
    written_files.append(html_path)
    stale = _remove_stale(out, {name for name, _ in figures} | {"summary.json", "index.html"})
    for claim in claims:
        mark = "ok " if claim["holds"] else "NO "
        print(f"{mark} {claim['section']}: {claim['claim']} — paper: {claim['paper']}; ours: {claim['ours']}"
              + ("" if claim["kind"] == "paper" else " [our departure]"))
    print(f"wrote {len(figures)} figures, summary.json and index.html to {out}")
    if stale:
        print(f"removed {', '.join(stale)} from {out} (left by an earlier reproduce, not rewritten by this one)")
    return 0


def _literal_run(output):
    """The two-mass experiment's run of the literal scheme (no preview), if it ran."""
    from ..experiments.paper import LITERAL

    try:
        return output.result(None, f"adaptive, {LITERAL}")
    except KeyError:
        return None


def _seeds_text(seeds: list[int]) -> str:
    """``Seed 0`` or ``Seeds 0-2 (claims judged on all: a verdict holds only if it holds for every seed)``."""
    if len(seeds) == 1:
        return f"Seed {seeds[0]}"
    return (f"Seeds {seeds[0]}-{seeds[-1]} (numbers shown as their range over the seeds; a "
            "verdict holds only if it holds for every seed)")


def _command_line(args) -> str:
    """The command as typed (``flexarm reproduce all --out results``), for the report."""
    argv = getattr(args, "argv", None)
    return "flexarm " + shlex.join(argv) if argv is not None else "flexarm"


def _remove_stale(out: Path, rewritten: set[str]) -> list[str]:
    """Remove the files of :data:`REPRODUCE_OUTPUTS` in ``out`` not in ``rewritten``
    (regular files with exactly those names; nothing else is touched). Returns their names."""
    removed = []
    for name in REPRODUCE_OUTPUTS:
        path = out / name
        if name in rewritten or path.is_symlink() or not path.is_file():
            continue
        try:
            path.unlink()
        except OSError as exc:
            warn(f"--out: could not remove the stale {path} ({exc.strerror or exc})")
            continue
        removed.append(name)
    return removed


def _count_of_seeds(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a whole number of seeds from 1 to {MAX_SEEDS}, got {text!r}") from None
    if not 1 <= value <= MAX_SEEDS:
        raise argparse.ArgumentTypeError(f"expected a whole number of seeds from 1 to {MAX_SEEDS}, got {text!r}")
    return value


def add_reproduce_command(sub):
    """Add ``flexarm reproduce`` to the ``flexarm`` subparsers ``sub``; returns its parser."""
    rep = sub.add_parser("reproduce", help="reproduce the paper's experiments (figures, summary, report)")
    rep.add_argument("experiment", choices=REPRODUCIBLE,
                     help="which experiments: single-mass (section 6.1, Figs. 11-14), two-mass "
                          "(section 6.2, Figs. 15-20) or all; single-move: beyond the paper, "
                          "adapting in the middle of the two-mass move (no return) beside the "
                          "four phases and an oracle, 18-162 g")
    rep.add_argument("--out", default="results", help="output folder (default: results); "
                     "reproduce's own files there that this run does not rewrite are removed")
    rep.add_argument("--seed", type=seed_number, default=0, help="sensor-noise seed (default 0)")
    rep.add_argument("--seeds", type=_count_of_seeds, default=1, metavar="N",
                     help="run the experiments for N seeds from --seed on and judge every claim "
                          "on all of them (default 1); the figures show the first")
    rep.set_defaults(func=cmd_reproduce)
    return rep
