"""The arm seen from above, moving: an animation of a run (``flexarm animate``,
``flexarm simulate --animate``; issue 29).

- :class:`ArmMotion`: what is drawn, from a run log (:meth:`ArmMotion.from_log`,
  docs/run-logs.md) or a :class:`~flexarm.sim.simulate.SimulationResult`
  (:meth:`ArmMotion.from_result`): times, motor and mass angles (the true ones when the
  log has them, else what the sensors read), the tip reference, the current, the phase;
- :func:`frame_times`: the run's instants shown, ``speed / fps`` apart;
- :func:`animation_figure`: the figure and a function drawing frame ``k`` on it;
- :func:`write_animation`: the frames to a GIF (Pillow) or an MP4 (ffmpeg, if installed).

What a frame shows, in metres, the hub at the origin: the hub; the beam through its
masses, deflected as the model's beam is — massless, Euler–Bernoulli, clamped at the hub
and loaded only at the masses, hence an exact cubic between them
(:func:`~flexarm.model.geometry.massless_beam_shape`, the model's own geometry; the mass
radii from the arm's matrices, :func:`~flexarm.model.geometry.radius_from_identified`);
each mass as a disc of the size a steel sphere of that mass would have (the payload at
the tip, drawn to the scale of its mass); the tip reference as a grey ghost (a line from
the hub at the reference angle and a ring at the tip's radius); the time and phase as
text; the current as a bar against the amplifier's limit.

Geometry of a mass: it sits at radius ``x_i`` and angle ``θ_i`` (the paper's mass angle,
seen from the hub): ``x_i (cos θ_i, sin θ_i)``. Between the masses a point at radius
``r`` is drawn at the angle ``θm + w(r)/r``, ``w`` the beam's deflection relative to the
hub's rotation (``w(x_i) = x_i (θ_i − θm)``, section 2), so the line passes exactly
through the masses.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..conventions import DEFAULT_FPS
from ..errors import FlexarmValueError, describe

__all__ = ["ArmMotion", "frame_times", "animation_figure", "write_animation", "check_animation_out",
           "ANIMATION_SUFFIXES", "STEEL_DENSITY", "DEFAULT_FPS", "BEAM_POINTS"]

ANIMATION_SUFFIXES = (".gif", ".mp4")
#: The density the masses are drawn with [kg/m³]: a disc of the radius of a steel sphere.
STEEL_DENSITY = 7850.0
#: Points along the beam drawn per element between two masses.
BEAM_POINTS = 16
#: The most frames one animation may have (a 10 min GIF at 25 fps is already 15 000).
MAX_FRAMES = 20000
_PHASE_NAMES = {0: "0 rest", 1: "1 identify", 2: "2 return", 3: "3 move", 4: "4 hold"}


@dataclass(frozen=True)
class ArmMotion:
    """A run as the animation draws it (SI units, arrays ``(N,)`` or ``(N, n)``).

    Attributes
    ----------
    arm
        The arm (its motor's current limit; its masses' radii, and masses with
        ``tip_mass`` as the tip's).
    t, motor_angle, mass_angles
        Sample instants [s], motor angle and mass angles (base to tip) [rad].
    tip_reference, current, phase
        The tip reference [rad], the current [A] and the phase code of 6.2.3, or ``None``.
    tip_mass
        The tip mass, payload included, of the run [kg].
    source
        What the angles are: ``"true"`` (the plant's) or ``"measured"``.
    """

    arm: object
    t: np.ndarray
    motor_angle: np.ndarray
    mass_angles: np.ndarray
    tip_reference: np.ndarray | None
    current: np.ndarray | None
    phase: np.ndarray | None
    tip_mass: float
    source: str

    @classmethod
    def from_log(cls, arm, log, *, tip_mass: float | None = None) -> "ArmMotion":
        """From a :class:`~flexarm.analysis.run_log.RunLog` of ``arm`` (its ``n`` mass
        columns): the ``true_*`` angles when all are logged (a simulation's log), else
        the measured ones; the applied current, else the commanded one; the tip mass
        ``tip_mass`` [kg], else the log's metadata's (Parquet), else the arm's."""
        extra = log.extra
        n = log.n
        true = [f"true_mass{i}_angle_rad" for i in range(1, n + 1)]
        if "true_motor_angle_rad" in extra and all(name in extra for name in true):
            motor = extra["true_motor_angle_rad"]
            masses = np.column_stack([extra[name] for name in true])
            source = "true"
        else:
            motor, masses, source = log.motor_angle, log.mass_angles, "measured"
        current = extra.get("applied_current_A", log.current_command)
        if tip_mass is None:
            tip_mass = log.metadata.get("tip_mass_kg") or arm.tip_mass
        return cls(arm=arm, t=np.asarray(log.t), motor_angle=np.asarray(motor),
                   mass_angles=np.asarray(masses), tip_reference=extra.get("tip_reference_rad"),
                   current=np.asarray(current), phase=extra.get("phase"),
                   tip_mass=float(tip_mass), source=source)

    @classmethod
    def from_result(cls, result) -> "ArmMotion":
        """From a :class:`~flexarm.sim.simulate.SimulationResult`: its true angles, applied
        current, tip reference and phase (when the controller reports them)."""
        return cls(arm=result.arm, t=np.asarray(result.t), motor_angle=np.asarray(result.motor_angle),
                   mass_angles=np.asarray(result.mass_angles),
                   tip_reference=result.signals.get("tip_reference"),
                   current=np.asarray(result.current), phase=result.signals.get("phase"),
                   tip_mass=float(result.arm.tip_mass), source="true")

    def positions(self) -> np.ndarray:
        """The masses' radii [m]; a :class:`FlexarmValueError` if the arm's matrices are
        not those of point masses on a massless beam (no radii to draw them at)."""
        from ..model.geometry import radius_from_identified

        radii = radius_from_identified(self.arm.beam)
        if radii is None:
            raise FlexarmValueError(f"ARM: {self.arm.name!r}: its beam matrices are not those of "
                                    "point masses on a massless beam (no radii fit them); "
                                    "expected an arm whose mass radii can be drawn")
        return np.asarray(radii, dtype=float)

    def masses(self) -> np.ndarray:
        """The masses [kg], the tip's the run's ``tip_mass``."""
        masses = np.array(self.arm.beam.masses, dtype=float)
        masses[-1] = self.tip_mass
        return masses


def _positive(field: str, value, expected: str) -> float:
    try:
        number = float(value)
    except (TypeError, ValueError):
        number = math.nan
    if not (math.isfinite(number) and number > 0):
        raise FlexarmValueError(f"{field}: expected {expected}, got {describe(value)}")
    return number


def frame_times(t, *, fps: float = DEFAULT_FPS, speed: float = 1.0) -> tuple[np.ndarray, np.ndarray]:
    """``(times, rows)``: the instants shown, ``t[0] + k · speed / fps`` up to ``t[-1]``
    (``⌊duration · fps / speed⌋ + 1`` frames), and the log row drawn at each (the last
    sample at or before it)."""
    fps = _positive("--fps", fps, "a frame rate > 0 (frames per second)")
    speed = _positive("--speed", speed, "a playback speed > 0 (1: real time, 2: twice as fast)")
    t = np.asarray(t, dtype=float)
    duration = float(t[-1] - t[0])
    count = int(math.floor(duration * fps / speed * (1 + 1e-12))) + 1
    if count > MAX_FRAMES:
        raise FlexarmValueError(f"--fps, --speed: {count} frames for {duration:g} s at {fps:g} "
                                f"fps and speed {speed:g}; expected at most {MAX_FRAMES} (a "
                                "higher --speed or a lower --fps)")
    times = t[0] + np.arange(count) * (speed / fps)
    rows = np.clip(np.searchsorted(t, times + 1e-9 * (speed / fps), side="right") - 1, 0, t.size - 1)
    return times, rows


def beam_points(motion: ArmMotion, rows) -> tuple[np.ndarray, np.ndarray]:
    """``(x, y)`` [m], each ``(frames, points)``: the beam drawn at the log rows ``rows``,
    from the hub through every mass (:data:`BEAM_POINTS` per element)."""
    from ..model.geometry import massless_beam_shape

    x = motion.positions()
    nodes = np.concatenate([[0.0], x])
    radii = np.concatenate([np.linspace(a, b, BEAM_POINTS, endpoint=False)
                            for a, b in zip(nodes[:-1], nodes[1:])] + [x[-1:]])
    motor = motion.motor_angle[rows][:, None]
    deflection = x[None, :] * (motion.mass_angles[rows] - motor)      # w(x_i), section 2
    w = massless_beam_shape(x, deflection, radii)
    with np.errstate(invalid="ignore", divide="ignore"):
        angle = motor + np.where(radii > 0, w / np.where(radii > 0, radii, 1.0), 0.0)
    at_mass = np.searchsorted(radii, x)   # exactly the masses' angles there
    angle[:, at_mass] = motion.mass_angles[rows]
    return radii * np.cos(angle), radii * np.sin(angle)


def _sphere_radius(mass: float) -> float:
    return (3.0 * mass / (4.0 * math.pi * STEEL_DENSITY)) ** (1.0 / 3.0)


def _square_limits(xlim, ylim, *, ratio: float):
    """``xlim``, ``ylim`` with the shorter widened about its centre so that width/height
    is ``ratio`` (that of the axes box): equal scales in x and y fill the box."""
    width, height = xlim[1] - xlim[0], ylim[1] - ylim[0]
    if width / height < ratio:
        grow = (height * ratio - width) / 2
        xlim = (xlim[0] - grow, xlim[1] + grow)
    else:
        grow = (width / ratio - height) / 2
        ylim = (ylim[0] - grow, ylim[1] + grow)
    return xlim, ylim


def animation_figure(motion: ArmMotion, *, fps: float = DEFAULT_FPS, speed: float = 1.0):
    """``(figure, times, draw)``: the figure (Agg canvas), the instants of the frames
    (:func:`frame_times`) and ``draw(k)``, which draws frame ``k`` and returns the artists
    it changed. The artists are named (``figure.animation_artists``: ``beam``, ``masses``
    (one circle each, tip last), ``tip``, ``ghost``, ``ghost_tip``, ``text``,
    ``current``) for tests and callers."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure
    from matplotlib.patches import Circle

    times, rows = frame_times(motion.t, fps=fps, speed=speed)
    xs, ys = beam_points(motion, rows)
    positions = motion.positions()
    masses = motion.masses()
    reach = positions[-1]
    limit = float(getattr(motion.arm.motor, "current_limit", math.nan) or math.nan)
    figure = Figure(figsize=(6.4, 6.4))
    FigureCanvasAgg(figure)
    ax = figure.add_axes([0.13, 0.2, 0.82, 0.72])
    bar_ax = figure.add_axes([0.13, 0.07, 0.82, 0.035])
    # fixed limits over the whole run: every beam point, the ghost and the discs
    pad = 1.4 * _sphere_radius(masses.max()) + 0.05 * reach
    everything_x = [xs.min(), xs.max(), 0.0]
    everything_y = [ys.min(), ys.max(), 0.0]
    if motion.tip_reference is not None:
        ref = np.asarray(motion.tip_reference)[rows]
        everything_x += [float((reach * np.cos(ref)).min()), float((reach * np.cos(ref)).max())]
        everything_y += [float((reach * np.sin(ref)).min()), float((reach * np.sin(ref)).max())]
    (x0, x1), (y0, y1) = _square_limits(
        (min(everything_x) - pad, max(everything_x) + pad),
        (min(everything_y) - pad, max(everything_y) + pad), ratio=(0.82 / 0.72))
    ax.set_xlim(x0, x1)
    ax.set_ylim(y0, y1)
    ax.set_aspect("equal", adjustable="box")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.grid(True, alpha=0.3)
    angles = "true angles" if motion.source == "true" else "measured angles"
    ax.set_title(f"{motion.arm.name} arm seen from above ({angles}; tip mass "
                 f"{motion.tip_mass * 1e3:.4g} g)", fontsize=10)
    ax.add_patch(Circle((0.0, 0.0), 0.04 * reach, color="0.25", zorder=4))   # the hub
    ghost, = ax.plot([], [], color="0.6", lw=1.2, ls="--", zorder=1, label="tip reference")
    ghost_tip = Circle((0.0, 0.0), _sphere_radius(masses[-1]), fill=False, ec="0.55", lw=1.2,
                       ls="--", zorder=1)
    ax.add_patch(ghost_tip)
    ghost_tip.set_visible(motion.tip_reference is not None)
    beam, = ax.plot([], [], color="tab:blue", lw=2.0, zorder=2, label="beam (deflection to scale)")
    discs = []
    for i, mass in enumerate(masses):
        disc = Circle((0.0, 0.0), _sphere_radius(mass), zorder=3,
                      color="tab:red" if i == masses.size - 1 else "tab:blue")
        ax.add_patch(disc)
        discs.append(disc)
    tip, = ax.plot([], [], "+", color="k", ms=8, zorder=5, label="tip (mass angle θn)")
    ax.legend(loc="upper left", fontsize=8, framealpha=0.8)
    text = ax.text(0.98, 0.02, "", transform=ax.transAxes, ha="right", va="bottom",
                   fontsize=10, family="monospace",
                   bbox={"facecolor": "white", "alpha": 0.8, "edgecolor": "0.8"})
    current = np.asarray(motion.current) if motion.current is not None else None
    span = limit if math.isfinite(limit) else (float(np.nanmax(np.abs(current))) or 1.0
                                                if current is not None else 1.0)
    bar_ax.set_xlim(-span, span)
    bar_ax.set_yticks([])
    bar_ax.axvline(0.0, color="0.3", lw=0.8)
    bar_ax.set_xlabel("motor current [A]" + (f" (amplifier limit ±{limit:g} A)"
                                             if math.isfinite(limit) else ""), fontsize=9)
    bar = bar_ax.barh([0.0], [0.0], height=0.8, color="tab:orange")[0]
    figure.animation_artists = {"beam": beam, "masses": discs, "tip": tip, "ghost": ghost,
                                "ghost_tip": ghost_tip, "text": text, "current": bar}

    def draw(k: int):
        row = rows[k]
        beam.set_data(xs[k], ys[k])
        angles_now = motion.mass_angles[row]
        for disc, radius, angle in zip(discs, positions, angles_now):
            disc.center = (radius * math.cos(angle), radius * math.sin(angle))
        tip.set_data([positions[-1] * math.cos(angles_now[-1])],
                     [positions[-1] * math.sin(angles_now[-1])])
        if motion.tip_reference is not None:
            ref = float(motion.tip_reference[row])
            if math.isfinite(ref):
                ghost.set_data([0.0, reach * math.cos(ref)], [0.0, reach * math.sin(ref)])
                ghost_tip.center = (reach * math.cos(ref), reach * math.sin(ref))
        phase = "—"
        if motion.phase is not None and math.isfinite(float(motion.phase[row])):
            phase = _PHASE_NAMES.get(int(motion.phase[row]), str(int(motion.phase[row])))
        text.set_text(f"t = {motion.t[row]:6.3f} s\nphase {phase}")
        if current is not None:
            bar.set_width(float(current[row]) if math.isfinite(current[row]) else 0.0)
        return [beam, tip, ghost, ghost_tip, text, bar, *discs]

    draw(0)
    return figure, times, draw


def check_animation_out(out, field: str = "--out") -> Path:
    """``out`` as a path, checked before any work: a ``.gif`` or ``.mp4`` suffix, and for
    an MP4 ffmpeg installed (matplotlib's ffmpeg writer); else a one-line
    :class:`FlexarmValueError` naming ``field`` (and ffmpeg)."""
    from matplotlib import animation

    path = Path(out)
    if path.suffix.lower() not in ANIMATION_SUFFIXES:
        raise FlexarmValueError(f"{field}: {str(out)!r} has no animation suffix; expected a .gif "
                                "or .mp4 path")
    if path.suffix.lower() == ".mp4" and not animation.writers.is_available("ffmpeg"):
        raise FlexarmValueError(f"{field}: {str(out)!r}: an MP4 needs ffmpeg, which is not "
                                "installed (not on PATH); expected a .gif path, or install ffmpeg")
    return path


def write_animation(motion: ArmMotion, out, *, fps: float = DEFAULT_FPS, speed: float = 1.0,
                    dpi: int = 80) -> Path:
    """Write the animation of ``motion`` to ``out``: ``.gif`` with Pillow, ``.mp4`` with
    ffmpeg (a :class:`FlexarmValueError` naming ffmpeg if it is not installed, checked
    before any frame is drawn). ``fps`` frames per second of the file, ``speed`` the run's
    seconds per second of playback. Returns ``out``."""
    from matplotlib import animation

    path = check_animation_out(out)
    figure, times, draw = animation_figure(motion, fps=fps, speed=speed)  # checks fps, speed
    writer = (animation.FFMpegWriter(fps=fps) if path.suffix.lower() == ".mp4"
              else animation.PillowWriter(fps=fps))
    with writer.saving(figure, str(path), dpi=dpi):
        for k in range(times.size):
            draw(k)
            writer.grab_frame()
    return path
