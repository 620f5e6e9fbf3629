"""The plant interface: Command down, Measurement up, and the Plant protocol that the DART plant and
the Dynamixel bus plant both implement."""

from __future__ import annotations

from dataclasses import dataclass, field
from enum import StrEnum
from typing import TYPE_CHECKING, Protocol, runtime_checkable

import numpy as np

if TYPE_CHECKING:
    from bpm_control.models.faults import FaultSet

NQ = 8  # actuated joints: j1..j7 and the gripper
GRIPPER = 7  # index of the gripper in q
DEFAULT_DT = 0.005  # control period (200 Hz): 10 QP steps per 50 ms policy step
DEFAULT_COMMAND_PERIOD = 0.05  # policy period (20 Hz)


def _vector(value: object, name: str, owner: str) -> np.ndarray:
    arr = np.array(value, dtype=float)
    if arr.shape != (NQ,):
        raise ValueError(f"{owner}.{name} must have {NQ} entries, got shape {arr.shape}")
    if not np.isfinite(arr).all():
        raise ValueError(f"{owner}.{name} contains NaN or inf: {arr.tolist()}")
    arr.flags.writeable = False
    return arr


class Actuation(StrEnum):
    """What moves a plant's links: the planned joint torques, or position servos closing their own
    loops on goals (the real arm). A str: `Actuation.SERVO == "servo"`, and it prints as "servo"."""

    TORQUE = "torque"
    SERVO = "servo"

    @classmethod
    def parse(cls, value: Actuation | str) -> Actuation:
        """The member for `value`; one ValueError naming it otherwise."""
        try:
            return cls(value)
        except ValueError:
            raise ValueError(
                f"actuation={value!r}; expected one of {', '.join(a.value for a in cls)}"
            ) from None


@dataclass(frozen=True)
class Command:
    """One control period's command; a plant uses the fields its actuators take.

    q_des, dq_des: joint position / velocity set-points (position servos); tau: joint torques
    (N·m; N for the gripper) for torque-driven plants. All default to zeros; NaN/inf is refused.
    goal: the joint goal these set-points are heading to (the controller's target within the
    limits), or None when it is q_des itself. A servo "lands" on a goal, not on each set-point on
    the way: an imprecise joint draws a new error per goal (the fault schedule reads this field).
    """

    q_des: np.ndarray = field(default_factory=lambda: np.zeros(NQ))
    dq_des: np.ndarray = field(default_factory=lambda: np.zeros(NQ))
    tau: np.ndarray = field(default_factory=lambda: np.zeros(NQ))
    goal: np.ndarray | None = None

    def __post_init__(self) -> None:
        names = ("q_des", "dq_des", "tau") if self.goal is None else ("q_des", "dq_des", "tau", "goal")
        try:  # one copy and one check for every field (a command is made every control period)
            rows = np.array([getattr(self, name) for name in names], dtype=float)
        except (ValueError, TypeError):
            rows = None
        if rows is None or rows.shape != (len(names), NQ) or not np.isfinite(rows).all():
            for name in names:  # the first bad field, named
                object.__setattr__(self, name, _vector(getattr(self, name), name, "Command"))
            return
        rows.flags.writeable = False
        for name, row in zip(names, rows, strict=True):
            object.__setattr__(self, name, row)

    @classmethod
    def unchecked(
        cls, q_des: np.ndarray, dq_des: np.ndarray, tau: np.ndarray, goal: np.ndarray | None = None
    ) -> Command:
        """A Command from vectors already known to be finite and of NQ entries (the controller's own
        record of what it planned), without the copies and checks a command from outside gets."""
        command = object.__new__(cls)
        for name, value in (("q_des", q_des), ("dq_des", dq_des), ("tau", tau), ("goal", goal)):
            object.__setattr__(command, name, value)
        return command

    @property
    def landing_goal(self) -> np.ndarray:
        """The goal a servo lands on: `goal`, or q_des when none was given."""
        return self.q_des if self.goal is None else self.goal


@dataclass(frozen=True)
class Measurement:
    """What the plant reports after a period.

    q, dq: encoder readings (rad, rad/s; m, m/s for the gripper). ee_pose: the observed end-effector
    pose (position, quaternion xyzw) or None without a pose source. The contact counts are summed over
    every physics step of the period: arm-arm, arm-table and arm-object contacts. servo_errors: on
    hardware, the error flags a servo's status packet carried (overload, overheating, ...), by joint;
    servo_health: each servo's present load (% of its torque limit), voltage (V) and temperature (°C).
    """

    t: float
    q: np.ndarray
    dq: np.ndarray
    ee_pose: tuple[np.ndarray, np.ndarray] | None = None
    self_contacts: int = 0
    table_contacts: int = 0
    object_contacts: int = 0
    servo_errors: dict[int, list[str]] = field(default_factory=dict)  # hardware: joint -> error flags
    servo_health: dict[int, dict[str, float]] = field(default_factory=dict)  # joint -> load %, voltage, °C
    actuation: Actuation | None = None  # what moves the links of the plant that measured (None: not said)


@runtime_checkable
class Plant(Protocol):
    """What a controller drives: the DART plant and the Dynamixel bus plant."""

    dt: float  # one control period of this plant, s

    def reset(self, q0: np.ndarray | None = None) -> Measurement: ...

    def apply(self, command: Command) -> None: ...

    def step(self) -> Measurement: ...

    def inject(self, faults: FaultSet) -> None: ...

    def close(self) -> None: ...
