"""Adaptation: payload estimation (section 5.1) and controller retuning (5.2)."""

from .payload_estimator import ESTIMATOR_METHODS, PayloadEstimator

__all__ = ["ESTIMATOR_METHODS", "PayloadEstimator"]
