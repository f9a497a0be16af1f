"""Metrics, batches, sweeps and reports computed from simulation results.

Names are imported on first use: building the command line's parser (``flexarm
--version``) must not load the simulator.
"""

from ..lazy import lazy_exports

_EXPORTS = {"RUN_RECORD_FIELDS": "metrics", "TipMetrics": "metrics", "run_record": "metrics",
            "tip_metrics": "metrics"}

__all__ = list(_EXPORTS)

__getattr__ = lazy_exports(__name__, globals(), _EXPORTS)
