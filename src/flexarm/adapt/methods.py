"""Names of the payload estimators (:class:`~flexarm.adapt.payload_estimator.PayloadEstimator`),
importable without the compiled blocks (the command line parses its options before it
loads them)."""

__all__ = ["ESTIMATOR_METHODS"]

#: ``"double-integration"`` (19), ``"acceleration"`` (18), ``"intermediate"`` (section
#: 5.1), and beyond the paper ``"output-error"`` (docs/estimation.md).
ESTIMATOR_METHODS = ("double-integration", "acceleration", "intermediate", "output-error")
