"""Numbers the layers share by convention, named once.

- :data:`FINAL_WINDOW`: the last part of a run whose tip error the metrics judge for
  stability (:func:`~flexarm.analysis.metrics.tip_metrics`), so the shortest run a
  controller accepts (``minimum_duration``) is its motion and this window after it;
- :data:`TIME_SLACK`: times compared with an instant (``t >= start``) are computed as
  ``k·T`` in floating point, so a sample within this of the instant counts as at it;
- :data:`DEFAULT_FPS`: the frame rate of an animation of the arm unless asked otherwise
  (:mod:`flexarm.report.animate` draws it, :mod:`flexarm.cli.animate` offers ``--fps``);
- :data:`COUNT_SLACK`: a count of steps or samples ``ceil(duration / period)`` takes a
  ratio within this (relative) of a whole number as that number.

Pure data: imported by every layer, it imports nothing.
"""

__all__ = ["FINAL_WINDOW", "TIME_SLACK", "COUNT_SLACK", "DEFAULT_FPS"]

#: The final window of a run [s]: its tip error there is the run's final error, and a
#: run must leave it after the motion.
FINAL_WINDOW = 0.3
#: A time within this of an instant counts as at it [s] (rounding of ``k·T``).
TIME_SLACK = 1e-12
#: A ratio within this of a whole number counts as that number (counts of steps).
COUNT_SLACK = 1e-9
#: Frames per second of an animation of the arm (``flexarm animate``, ``--animate``).
DEFAULT_FPS = 25
