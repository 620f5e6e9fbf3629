"""Plants: the Plant protocol, the DART plant and its world, and joint faults."""
from bpm_control.sim.dart_plant import DEFAULT_DT, HOME, DartPlant
from bpm_control.sim.faults import MODES, Fault, FaultSet
from bpm_control.sim.plant import Plant
from bpm_control.sim.types import Command, Measurement

__all__ = ["DartPlant", "DEFAULT_DT", "HOME", "Fault", "FaultSet", "MODES", "Plant", "Command", "Measurement"]
