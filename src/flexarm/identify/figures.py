"""Figures of the identification: the excitation run, the fit (measured over simulated
angles, the frequency responses) and the validation. Each returns a
``matplotlib.figure.Figure`` (Agg canvas; ``fig.savefig(path)``)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import scipy.signal

from ..model.arm import Arm
from .fit import Identification, residuals
from .logs import Experiment
from .validation import Validation, channel_names

__all__ = ["excitation_figure", "identification_figure", "validation_figure",
           "frequency_response", "empirical_response"]

#: The time window the identification figure shows [s] (dense oscillations: a window).
WINDOW = 3.0


def _figure(width: float, height: float):
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(width, height))
    FigureCanvasAgg(fig)
    return fig


def excitation_figure(result, *, title: str | None = None):
    """An excitation run (:func:`flexarm.simulate` with the ``excite`` controller): the
    motor reference and angle [mrad] (top), the beam's deflections ``θ_i − θm`` [mrad]
    (middle), the commanded current with the amplifier's limit [A] (bottom), against
    time [s]."""
    fig = _figure(10, 7.5)
    top, middle, bottom = fig.subplots(3, 1, sharex=True)
    t = result.t
    reference = result.signals.get("motor_reference")
    if reference is not None:
        top.plot(t, reference * 1e3, color="black", lw=0.8, ls="--", label="motor reference θmr")
    top.plot(t, result.measured_motor_angle * 1e3, color="tab:blue", lw=0.8,
             label="motor angle θm (encoder)")
    top.set_ylabel("motor angle [mrad]")
    deflection = result.measured_mass_angles - result.measured_motor_angle[:, None]
    for i in range(deflection.shape[1]):
        label = "tip" if i == deflection.shape[1] - 1 else f"mass {i + 1}"
        middle.plot(t, deflection[:, i] * 1e3, lw=0.6, label=f"θ − θm, {label} (measured)")
    middle.set_ylabel("deflection [mrad]")
    bottom.plot(t, result.current_command, color="tab:green", lw=0.6, label="current command")
    limit = result.arm.motor.current_limit
    for sign in (1, -1):
        bottom.axhline(sign * limit, color="tab:red", lw=1.0,
                       label="amplifier limit" if sign > 0 else None)
    bottom.set_ylabel("current [A]")
    bottom.set_xlabel("time [s]")
    for ax in (top, middle, bottom):
        ax.grid(True, alpha=0.3)
        ax.legend(loc="upper right", fontsize=8)
    fig.suptitle(title or f"{result.arm.name}: identification experiment (excitation)",
                 fontsize=11)
    fig.tight_layout()
    return fig


def frequency_response(arm: Arm, omega: np.ndarray) -> np.ndarray:
    """``Θ(jω)/θm(jω)`` of the arm's beam with its damping, ``(len(ω), n)``:
    ``(s²I + sD − a)⁻¹(−a − sD)·1`` with ``a = M⁻¹EI·A`` and ``D`` the damping block of
    :meth:`~flexarm.model.arm.Arm.plant_matrices`."""
    n = arm.n
    f, _ = arm.plant_matrices()
    a, d = f[2 + n:, 2:2 + n], -f[2 + n:, 2 + n:]
    ones = np.ones(n)
    out = np.empty((omega.size, n), dtype=complex)
    for k, w in enumerate(omega):
        s = 1j * w
        out[k] = np.linalg.solve(s * s * np.eye(n) + s * d - a, -(a + s * d) @ ones)
    return out


def empirical_response(experiment: Experiment, segment: float = 8.0):
    """``(ω, H)``: Welch's H1 estimate of ``Θ/θm`` from the measured angles (segments of
    ``segment`` s, Hann windows, half overlap)."""
    fs = 1.0 / experiment.period
    size = min(len(experiment), int(round(segment * fs)))
    motor = experiment.motor - experiment.motor.mean()
    freq, pxx = scipy.signal.welch(motor, fs=fs, nperseg=size)
    h = np.empty((freq.size, experiment.n), dtype=complex)
    for i in range(experiment.n):
        _, pxy = scipy.signal.csd(motor, experiment.masses[:, i] - experiment.masses[:, i].mean(),
                                  fs=fs, nperseg=size)
        h[:, i] = pxy / np.where(pxx > 0, pxx, np.inf)
    return 2 * np.pi * freq, h


def identification_figure(result: Identification, experiments: list[Experiment]):
    """Left: the first log's measured and simulated angles over a :data:`WINDOW` s window
    in its middle (motor, then the masses, the tip last) [mrad]; right: ``|Θ_i/θm|`` [dB]
    and its phase [deg], the log's Welch estimate beside the identified model's, the
    identified clamped frequencies marked."""
    n = result.parameters.n
    experiment = experiments[0]
    options = dict(radii=result.radii, torque_constant=result.torque_constant,
                   current_limit=result.current_limit)
    residual = residuals(result.parameters, [experiment], **options)[0]
    measured = np.column_stack([experiment.motor, experiment.masses])
    offset = measured.mean(axis=0)
    simulated = measured - residual - offset            # both less their mean
    fig = _figure(13, 2.2 * (n + 1) + 1.0)
    grid = fig.add_gridspec(n + 1, 2, width_ratios=[1.4, 1.0])
    middle = 0.5 * (experiment.t[0] + experiment.t[-1])
    window = (experiment.t >= middle - WINDOW / 2) & (experiment.t <= middle + WINDOW / 2)
    names = channel_names(n)
    first = None
    for row in range(n + 1):
        ax = fig.add_subplot(grid[row, 0], sharex=first)
        first = first or ax
        label = names[row] + (" (tip)" if row == n and n > 0 else "")
        ax.plot(experiment.t[window], (measured[window, row] - offset[row]) * 1e3,
                color="0.55", lw=1.6, label=f"{label}, measured")
        ax.plot(experiment.t[window], simulated[window, row] * 1e3, color="tab:blue", lw=0.9,
                label=f"simulated (residual RMS {result.noise[row] * 1e3:.3g} mrad)")
        ax.set_ylabel("angle − mean [mrad]")
        ax.legend(loc="upper right", fontsize=8)
        ax.grid(True, alpha=0.3)
    ax.set_xlabel(f"time [s] ({WINDOW:g} s in the middle of {Path(experiment.path).name})")
    omega, h = empirical_response(experiment)
    keep = (omega > 0) & (omega <= 1.5 * result.modal.omega.max() * 1.5)
    model = frequency_response(result.arm, omega[keep])
    magnitude = fig.add_subplot(grid[: (n + 1) // 2 + 1, 1])
    phase = fig.add_subplot(grid[(n + 1) // 2 + 1:, 1], sharex=magnitude)
    for i in range(n):
        label = "tip" if i == n - 1 else f"mass {i + 1}"
        line, = magnitude.semilogx(omega[keep], 20 * np.log10(np.abs(h[keep, i])), lw=0.8,
                                   alpha=0.6, label=f"{label}: log (Welch)")
        magnitude.semilogx(omega[keep], 20 * np.log10(np.abs(model[:, i])), lw=1.6,
                           color=line.get_color(), ls="--", label=f"{label}: identified model")
        phase.semilogx(omega[keep], np.degrees(np.angle(h[keep, i])), lw=0.8, alpha=0.6,
                       color=line.get_color())
        phase.semilogx(omega[keep], np.degrees(np.angle(model[:, i])), lw=1.6, ls="--",
                       color=line.get_color())
    for w in result.arm.natural_frequencies():
        for ax in (magnitude, phase):
            ax.axvline(w, color="0.3", lw=0.8, ls=":")
    magnitude.set_ylabel("|θ_i / θm| [dB]")
    magnitude.set_title("clamped modes (dotted): " + ", ".join(
        f"{w:.4g}" for w in result.arm.natural_frequencies()) + " rad/s", fontsize=9)
    magnitude.legend(loc="lower left", fontsize=7)
    phase.set_ylabel("phase [deg]")
    phase.set_xlabel("frequency ω [rad/s]")
    for ax in (magnitude, phase):
        ax.grid(True, which="both", alpha=0.3)
    fig.suptitle(f"{result.arm.name}: identified from " + ", ".join(
        Path(e.path).name for e in experiments), fontsize=11)
    fig.tight_layout()
    return fig


def validation_figure(result: Validation):
    """Each channel (motor, masses, the tip last): measured and simulated angle [mrad]
    against time [s] (left) and their difference (right), its fit in the title."""
    n = result.arm.n
    log = result.log
    fig = _figure(13, 2.2 * (n + 1) + 0.8)
    axes = fig.subplots(n + 1, 2, sharex=True, squeeze=False,
                        gridspec_kw={"width_ratios": [1.5, 1.0]})
    for row, channel in enumerate(result.channels):
        left, right = axes[row]
        label = channel.name + (" (tip)" if row == n else "")
        left.plot(log.t, result.measured[:, row] * 1e3, color="0.55", lw=1.6,
                  label=f"{label}, measured")
        left.plot(log.t, result.simulated[:, row] * 1e3, color="tab:blue", lw=0.9,
                  label="simulated on the logged current")
        left.set_title(f"{label}: fit {channel.fit_percent:.1f} %", fontsize=9)
        left.set_ylabel("angle [mrad]")
        left.legend(loc="best", fontsize=8)
        right.plot(log.t, (result.measured[:, row] - result.simulated[:, row]) * 1e3,
                   color="tab:red", lw=0.6, label="measured − simulated")
        right.set_title(f"RMS {channel.rms_error * 1e3:.3g} mrad; worst band "
                        f"{channel.worst_band[0]:.3g}-{channel.worst_band[1]:.3g} rad/s", fontsize=9)
        right.set_ylabel("error [mrad]")
        right.legend(loc="best", fontsize=8)
        for ax in (left, right):
            ax.grid(True, alpha=0.3)
    axes[-1, 0].set_xlabel("time [s]")
    axes[-1, 1].set_xlabel("time [s]")
    fig.suptitle(f"{result.arm.name} on {Path(log.path).name}", fontsize=11)
    fig.tight_layout()
    return fig
