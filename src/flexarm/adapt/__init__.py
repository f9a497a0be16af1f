"""Adaptation: payload estimation (section 5.1) and controller retuning (5.2).

Names are imported on first use (:mod:`flexarm.lazy`): the estimators' names
(:mod:`flexarm.names`, their home) load without the compiled blocks.
"""

from ..lazy import lazy_exports

_EXPORTS = {"ESTIMATOR_METHODS": ".names", "PayloadEstimator": "payload_estimator"}

__all__ = list(_EXPORTS)


__getattr__ = lazy_exports(__name__, globals(), _EXPORTS)
