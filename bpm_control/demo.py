"""The demo: a reach pose tracked through the QP safety layer, healthy and with a fault."""
from __future__ import annotations

import numpy as np

from bpm_control.controllers import QPController
from bpm_control.models import Arm
from bpm_control.sim import HOME, DartPlant, FaultSet

# A reach pose: hand low over the table's near-left quarter, approach axis down.
REACH_POSE = np.array([0.35, 0.85, 1.25, 0.0, 0.60, 0.0, 0.45, 0.03])


def track(arm: Arm, faults: FaultSet, target: np.ndarray, seconds: float, seed: int) -> dict:
    plant = DartPlant(arm, with_object=False, seed=seed)
    m = plant.reset(HOME)
    plant.inject(faults)
    controller = QPController(arm, dt=plant.dt)
    self_contacts = table_contacts = 0
    flagged = False
    for _ in range(int(round(seconds / plant.dt))):
        r = controller.solve(m, target)
        plant.apply(r.command)
        m = plant.step()
        self_contacts += m.self_contacts
        table_contacts += m.table_contacts
        flagged |= r.hidden_fault
    intended, _ = arm.ee_pose(target)
    return {
        "faults": str(faults),
        "joint_error_rad": (m.q - target).tolist(),
        "ee_error_m": float(np.linalg.norm(m.ee_pose[0] - intended)),
        "self_contacts": self_contacts,
        "table_contacts": table_contacts,
        "hidden_fault_flagged": bool(flagged),
        "stalled_joints": [int(i) + 1 for i in np.flatnonzero(controller.last_result.frozen)],
    }


def tracking_demo(fault: str | None = None, seconds: float = 2.0, seed: int = 0) -> dict:
    """Healthy run, then the same target with `fault` (or a random single fault drawn from `seed`)."""
    arm = Arm.default()
    if fault is None:
        rng = np.random.default_rng(seed)
        faults = FaultSet.sample(str(rng.choice(["frozen", "offset", "imprecise"])), 1, rng)
    else:
        faults = FaultSet.parse(fault)
    runs = [track(arm, FaultSet(), REACH_POSE, seconds, seed), track(arm, faults, REACH_POSE, seconds, seed)]
    return {"target_q": REACH_POSE.tolist(), "seconds": seconds, "seed": seed, "runs": runs}
