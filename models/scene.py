"""The fixed scene around the arm: the table and the graspable object (world frame, metres).

World z = 0 is the table-top plane; the arm's base sits on the frame 0.30 m above it.
Both the Pinocchio collision model and the DART world are built from these numbers.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Box:
    """An axis-aligned box given by its centre and full side lengths."""

    center: tuple[float, float, float]
    size: tuple[float, float, float]


TABLE = Box(center=(0.32, 0.0, -0.02), size=(0.50, 0.80, 0.04))
OBJECT = Box(center=(0.25, 0.0, 0.03), size=(0.025, 0.025, 0.06))  # fits the 3.7 cm jaws at any yaw
OBJECT_MASS = 0.05  # kg

# The reachable table area where targets are drawn (x, y ranges of the object's centre).
WORKSPACE_X = (0.16, 0.34)
WORKSPACE_Y = (-0.16, 0.16)

# Home: hand above the table centre, approach axis straight down (reachable with a frozen shoulder).
HOME = np.array([0.0, 1.4, 0.98, 0.0, 2.06, 0.0, -1.3, 0.02])
