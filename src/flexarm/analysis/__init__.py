"""Metrics computed from simulation results."""

from .metrics import RUN_RECORD_FIELDS, TipMetrics, run_record, tip_metrics

__all__ = ["RUN_RECORD_FIELDS", "TipMetrics", "run_record", "tip_metrics"]
