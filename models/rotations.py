"""Rotation matrix → quaternion, without the row-major leak.

eigenpy 3.13 (Pinocchio 4.1's bindings) leaks 80 bytes on every `pin.Quaternion(R)` whose `R` is a
C-ordered numpy array (a DART transform's rotation is one); a column-major copy does not leak
(`scripts/memory_profile.py` shows the difference).
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin


def quaternion_xyzw(rotation: np.ndarray) -> np.ndarray:
    """The unit quaternion (x, y, z, w) of a 3×3 rotation matrix."""
    return pin.Quaternion(np.asfortranarray(rotation, dtype=float)).coeffs().copy()
