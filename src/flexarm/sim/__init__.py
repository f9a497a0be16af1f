"""Nonlinear plant, sensors and the sampled-data simulator."""

from .plant import Plant, PlantState
from .sensors import Sensors
from .simulate import SimulationResult, simulate

__all__ = ["Plant", "PlantState", "Sensors", "SimulationResult", "simulate"]
