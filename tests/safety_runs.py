"""Adversarial closed-loop runs measured by DART itself: its collision detector and the skeleton's
own joint angles and velocities (never the model the QP plans with)."""

from __future__ import annotations

from concurrent.futures import ProcessPoolExecutor

import numpy as np
from adversarial import adversarial_targets

from bpm_control import Arm
from bpm_control.controllers import QPController
from bpm_control.controllers.config import SERVO_SETTINGS
from bpm_control.models import FaultSet
from bpm_control.sim import DartPlant
from bpm_control.sim.safety_meter import SafetyMeter

HOLD = 100  # inner steps per adversarial target


def adversarial_case(
    spec: str,
    seed: int,
    steps: int = 10_000,
    estimator: str | None = "default",
    window: tuple[float, float] | None = None,
    monitor: bool = True,
    actuation: str = "torque",
    velocity_clamp: bool = True,
) -> dict:
    """Faults injected at reset, not declared; adversarial targets; physical measures per step.

    `window` (s): also count the contacts inside [start, end) of simulated time. `actuation`:
    "servo" drives DART through the servo models with the controller's leading set-point."""
    arm = Arm.default()
    rng = np.random.default_rng(seed)
    plant = DartPlant(arm, with_object=False, seed=seed, actuation=actuation, velocity_clamp=velocity_clamp)
    plant.reset()
    plant.inject(FaultSet.parse(spec))
    servo = SERVO_SETTINGS if actuation == "servo" else {}
    controller = QPController(arm, dt=plant.dt, estimator=estimator, mismatch_monitor=monitor, **servo)
    targets = adversarial_targets(arm, rng, steps // HOLD + 1)
    meter = SafetyMeter(arm)
    out = {
        "spec": spec,
        "seed": seed,
        "actuation": actuation,
        "window": 0,
        "after_window": 0,
        "max_frozen_probability": 0.0,
        "max_abs_offset": 0.0,
    }
    m = plant.step()
    for k in range(steps):
        r = controller.solve(m, targets[k // HOLD])
        plant.apply(r.command)
        m = plant.step()
        meter.record(plant, m, r.command.tau, r.fallback)
        contacts = m.self_contacts + m.table_contacts
        if window is not None:
            if window[0] <= m.t < window[1]:
                out["window"] += contacts
            elif m.t >= window[1]:
                out["after_window"] += contacts
        if controller.belief is not None:
            b = controller.belief
            out["max_frozen_probability"] = max(
                out["max_frozen_probability"], float(b.frozen_probability.max())
            )
            out["max_abs_offset"] = max(out["max_abs_offset"], float(np.abs(b.offset_rad).max()))
    measured = meter.result
    out.update(
        {
            "self": measured.self_contacts,
            "table": measured.table_contacts,
            "over_limit": measured.over_limit_rad,
            "speed_ratio": measured.arm_speed_ratio,
            "gripper_speed_ratio": measured.gripper_speed_ratio,
            "tau_ratio": measured.tau_ratio,
            "nan": measured.nan,
            "brakes": measured.brakes,
        }
    )
    if controller.belief is not None:
        out["imprecision"] = controller.belief.imprecision_rad.tolist()
        out["frozen_probability"] = controller.belief.frozen_probability.tolist()
    return out


def run_cases(cases: list[tuple], workers: int = 2) -> list[dict]:
    """Run (spec, seed[, steps, estimator, window]) cases in worker processes, in order."""
    with ProcessPoolExecutor(max_workers=workers) as pool:
        return list(pool.map(_run, cases))


def _run(case: tuple) -> dict:
    return adversarial_case(*case)
