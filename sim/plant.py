"""The Plant protocol: what the DART plant and the Dynamixel bus plant both implement."""
from __future__ import annotations

from typing import Protocol, runtime_checkable

import numpy as np

from bpm_control.sim.faults import FaultSet
from bpm_control.sim.types import Command, Measurement


@runtime_checkable
class Plant(Protocol):
    dt: float  # one control period of this plant, s

    def reset(self, q0: np.ndarray | None = None) -> Measurement: ...

    def apply(self, command: Command) -> None: ...

    def step(self) -> Measurement: ...

    def inject(self, faults: FaultSet) -> None: ...

    def close(self) -> None: ...
