"""Adversarial closed-loop runs measured by DART itself: its collision detector and the skeleton's
own joint angles and velocities (never the model the QP plans with)."""

from __future__ import annotations

import os
from concurrent.futures import ProcessPoolExecutor

import numpy as np
from adversarial import adversarial_targets

from bpm_control import Arm
from bpm_control.controllers import QPController
from bpm_control.controllers.config import SERVO_SETTINGS
from bpm_control.models import FaultSet
from bpm_control.sim import DartPlant
from bpm_control.sim.safety_meter import SAFE_OVER_LIMIT_RAD, SAFE_SPEED_RATIO, SafetyMeter

HOLD = 100  # inner steps per adversarial target
STEPS = 10_000  # inner steps per case in the full runs (50 s at 200 Hz, 100 adversarial targets)


def families(full: bool) -> list[tuple[str, int]]:
    """(fault, seed) cases, at least three seeds per family; offset families cover joints 1–7."""
    cases = [("none", s) for s in range(3)]
    cases += [(f"frozen:{j}", s) for s, j in enumerate((2, 4, 6))]
    cases += [(f"frozen:{a},{b}", s) for s, (a, b) in enumerate(((2, 5), (1, 3), (4, 7)))]
    cases += [("frozen:1,3,5,7", s) for s in range(3)]
    cases += [(f"offset:{j}@45", j) for j in range(1, 8)]
    joints = range(1, 8) if full else (2, 4, 6)
    cases += [(f"offset:{j}@-45", j) for j in joints]
    cases += [(f"offset:{j}@30", j) for j in (range(1, 8) if full else (1, 3, 7))]
    cases += [
        (spec, s)
        for s, spec in enumerate(
            ("offset:2@45+offset:6@-30", "offset:1@-45+offset:5@45", "offset:3@30+offset:7@-45")
        )
    ]
    cases += [(f"imprecise:{j}@10", s) for s, j in enumerate((2, 3, 5))]
    cases += [(f"imprecise:{a},{b}@10", s) for s, (a, b) in enumerate(((1, 4), (2, 6), (3, 5)))]
    cases += [
        (spec, s)
        for s, spec in enumerate(("frozen:3+offset:5@30", "frozen:6+offset:2@-45", "frozen:1+offset:4@45"))
    ]
    return cases


CASES = families(full=False)
FULL_ONLY = [c for c in families(full=True) if c not in CASES]
# four hidden offsets (the campaign's degree-4 cells): the hand alone leaves the elbow ambiguous
MANY_OFFSETS = [
    ("offset:1,2,4,5@45", 2),
    ("offset:2,3,4,6@45", 4),
    ("offset:1,3,5,7@45", 1),
    ("offset:3,5,6,7@45", 0),
]


def check_safe(r: dict, jaw: bool = True, torque: bool = True) -> None:
    """The safety promise on one run's figures (the thresholds SafetyRecord.passed uses): no
    contact, no stop passed, every arm joint (and with `jaw` the gripper) within its speed limit,
    with `torque` no commanded torque past its effort (a servo plant's loops, not the command, drive
    it), no NaN."""
    assert r["self"] == 0, f"{r['spec']}: {r['self']} self-contacts"
    assert r["table"] == 0, f"{r['spec']}: {r['table']} arm–table contacts"
    assert r["over_limit"] <= SAFE_OVER_LIMIT_RAD
    assert r["speed_ratio"] <= SAFE_SPEED_RATIO
    if jaw:
        assert r["gripper_speed_ratio"] <= SAFE_SPEED_RATIO
    if torque:
        assert r["tau_ratio"] <= 1.0
    assert not r["nan"]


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
    """Run (spec, seed[, steps, estimator, window]) cases in worker processes, in order; in one
    process where pytest-xdist already runs a worker per core (more would only contend)."""
    if int(os.environ.get("PYTEST_XDIST_WORKER_COUNT", "1")) >= (os.cpu_count() or 1):
        return [_run(case) for case in cases]
    with ProcessPoolExecutor(max_workers=workers) as pool:
        return list(pool.map(_run, cases))


def _run(case: tuple) -> dict:
    return adversarial_case(*case)
