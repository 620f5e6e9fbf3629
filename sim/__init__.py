"""The DART plant (torque-driven arm, table, object, faults acting on the physics) and its world.

Command, Measurement, Plant, Fault, FaultSet, MODES, HOME and DEFAULT_DT live in bpm_control.models;
they are re-exported here so that `from bpm_control.sim import DartPlant, FaultSet, HOME` works.
"""

from bpm_control.models.faults import MODES, Fault, FaultSet
from bpm_control.models.plant import DEFAULT_DT, Command, Measurement, Plant
from bpm_control.models.scene import HOME
from bpm_control.sim.dart_plant import DartPlant

__all__ = ["DartPlant", "DEFAULT_DT", "HOME", "Fault", "FaultSet", "MODES", "Plant", "Command", "Measurement"]
