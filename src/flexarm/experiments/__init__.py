"""The paper's experiments (section 6) as runnable, checkable code."""

from .paper import EXPERIMENTS, ExperimentOutput, Run, run_experiment

__all__ = ["EXPERIMENTS", "ExperimentOutput", "Run", "run_experiment"]
