"""Nonlinear plant, sensors and the sampled-data simulator."""

from .faults import (AmplifierSaturation, CalibrationOffset, EncoderQuantisation, Fault,
                     FrictionScale, NoiseBurst, PayloadChange, SampleJitter, SensorDropout,
                     SensorGlitch, StuckSensor)
from .plant import Plant, PlantState
from .sensors import Sensors
from .simulate import SimulationResult, simulate

__all__ = ["Plant", "PlantState", "Sensors", "SimulationResult", "simulate", "Fault",
           "SensorDropout", "NoiseBurst", "StuckSensor", "SensorGlitch", "EncoderQuantisation",
           "CalibrationOffset",
           "SampleJitter", "FrictionScale", "PayloadChange", "AmplifierSaturation"]
