"""System identification of an arm from its run logs (issue 25, docs/identification.md):
the checks a log must pass
(:mod:`.logs`), the model on a logged current (:mod:`.replay`), the grey-box fit of the
model (1)–(3) (:mod:`.parameters`, :mod:`.start`, :mod:`.fit`), its validation on another
log (:mod:`.validation`), the commands ``flexarm identify`` and ``flexarm validate``
(:mod:`.cli`, :mod:`.report`, :mod:`.figures`). The experiment itself, an
excitation that needs no beam model, is a controller: :mod:`flexarm.control.excitation`.

    ctrl = flexarm.build_controller(arm, "excite")        # or control.excitation.build_excitation
    write_run_log(flexarm.simulate(arm, ctrl), "id.csv")  # or log a real arm
    experiments = read_experiments(["id.csv"], n, current_limit=3.0, band=(2.0, 100.0))
    result = identify(experiments, radii=..., torque_constant=..., current_limit=3.0,
                      band=(2.0, 100.0))                   # result.arm: the identified arm

The names are imported when first used.
"""

from ..lazy import lazy_exports

_EXPORTS = {
    "read_experiments": "logs",
    "Experiment": "logs", "Replay": "replay", "Parameters": "parameters",
    "identify": "fit", "Identification": "fit", "validate": "validation",
    "Validation": "validation", "measured_on": "sensing",
}

__all__ = sorted(_EXPORTS)

__getattr__ = lazy_exports(__name__, globals(), _EXPORTS)
