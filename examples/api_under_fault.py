"""The Python API under a sudden fault: the DART plant, the QP safety layer, the estimator's belief.

    python examples/api_under_fault.py [--fault "frozen:2+offset:5@30"] [--seconds 2] [--seed 0]

Drives the arm toward a joint target while the faults strike, then prints what the fault estimator
came to believe, what DART measured (contacts, the most a joint went past its stop) and the hand's
final distance from where the target puts it on the model.
"""

from __future__ import annotations

import argparse

import numpy as np

from bpm_control import Arm
from bpm_control.controllers import QPController
from bpm_control.models import HOME, FaultSet
from bpm_control.sim import DartPlant
from bpm_control.sim.safety_meter import SafetyMeter


def main(argv: list[str] | None = None) -> dict:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--fault", default="frozen:2+offset:5@30", help="fault spec (default %(default)s)")
    parser.add_argument("--seconds", type=float, default=2.0, help="simulated seconds (default %(default)s)")
    parser.add_argument("--seed", type=int, default=0, help="the plant's seed (default %(default)s)")
    args = parser.parse_args(argv)
    faults = FaultSet.parse(args.fault)  # a bad spec is refused here, before any work

    arm = Arm.default()
    plant = DartPlant(arm, with_object=False, seed=args.seed)
    controller = QPController.for_plant(arm, plant)
    meter = SafetyMeter(arm)  # DART's own contacts and the skeleton's joint angles and speeds
    m = plant.reset()
    plant.inject(faults)
    target = np.clip(HOME + 0.3, arm.lower, arm.upper)
    for _ in range(int(round(args.seconds / plant.dt))):
        result = controller.solve(m, target)
        plant.apply(result.command)
        m = plant.step()
        meter.record(plant, m, result.command.tau, result.fallback)
    safety = meter.result
    out = {
        "injected": str(faults),
        "believed": str(controller.belief.faults()),
        "contacts": safety.self_contacts + safety.table_contacts,
        "most_past_a_stop_rad": safety.over_limit_rad,
        "fastest_joint_over_its_limit": safety.arm_speed_ratio,
    }
    for key, value in out.items():
        print(f"{key}: {value}")
    return out


if __name__ == "__main__":
    main()
