"""Joint faults: frozen, offset, imprecise. The physics is in the plants; this is the spec.

String form, several joined by '+':  ``mode:joints[@magnitude_deg][:t=onset_s]``
e.g. ``frozen:2,5``, ``frozen:3@45``, ``offset:3@-30``, ``imprecise:1,4@10:t=0.5``.
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from collections.abc import Iterable, Iterator
from dataclasses import dataclass
from functools import lru_cache
from importlib import resources
from typing import Literal

import numpy as np

Mode = Literal["frozen", "offset", "imprecise"]
MODES: tuple[str, ...] = ("frozen", "offset", "imprecise")
FAULTABLE_JOINTS = range(1, 8)  # joints 1..7; joint 8 is the gripper
DEFAULT_MAGNITUDE_DEG = {"offset": 45.0, "imprecise": 10.0}
MAX_IMPRECISION_DEG = 45.0  # a larger "imprecision" is no servo error but a broken joint
LIMIT_TOLERANCE = 1e-6  # rad: the URDF writes limits to 6 decimals
MAX_ONSET_S = 3600.0  # an onset later than an hour never fires in any run: a typo


def check_modes(modes: list[str]) -> list[str]:
    """`modes` if each is a fault mode, else one error naming the first that is not."""
    for m in modes:
        if m not in MODES:
            raise ValueError(f"unknown fault mode {m!r}; expected some of {', '.join(MODES)}")
    return modes


@lru_cache(maxsize=1)
def joint_limits() -> dict[int, tuple[float, float]]:
    """(lower, upper) rad of joints 1..7 from the shipped URDF (read as XML: no model is built)."""
    root = ET.fromstring((resources.files("bpm_control.models") / "arm.urdf").read_text())
    limits = {}
    for k in FAULTABLE_JOINTS:
        limit = root.find(f"joint[@name='joint{k}']/limit")
        if limit is None:
            raise ValueError(f"arm.urdf has no limits for joint{k}")
        limits[k] = (float(limit.get("lower", "nan")), float(limit.get("upper", "nan")))
    return limits


def check_frozen_angle(fault: Fault, lower: float, upper: float) -> None:
    """One clear error for a frozen angle outside [lower, upper] (rad)."""
    if (
        fault.magnitude is not None
        and not lower - LIMIT_TOLERANCE <= fault.magnitude <= upper + LIMIT_TOLERANCE
    ):
        raise ValueError(
            f"frozen angle {math.degrees(fault.magnitude):.1f}° of joint {fault.joint} outside its "
            f"limits [{math.degrees(lower):.1f}°, {math.degrees(upper):.1f}°]"
        )


@dataclass(frozen=True)
class Fault:
    """One faulty joint.

    joint: 1..7 (user numbering). magnitude (rad): frozen — the angle it sticks at (None: where it
    is at onset); offset — δ, link angle minus servo angle; imprecise — m, the bound of ε ~ U(−m, m).
    onset: simulated seconds after injection at which the joint fails (0 = at once).
    """

    mode: Mode
    joint: int
    magnitude: float | None = None
    onset: float = 0.0

    def __post_init__(self) -> None:
        if self.mode not in MODES:
            raise ValueError(f"unknown fault mode {self.mode!r}; expected one of {', '.join(MODES)}")
        if isinstance(self.joint, bool) or not isinstance(self.joint, (int, np.integer)):
            raise ValueError(f"fault joint must be an integer 1..7, got {self.joint!r}")
        if self.joint == 8:
            raise ValueError("joint 8 is the gripper; faults apply to joints 1..7")
        if self.joint not in FAULTABLE_JOINTS:
            raise ValueError(f"fault joint {self.joint} out of range; joints are numbered 1..7")
        m = self.magnitude
        if m is not None and not math.isfinite(m):
            raise ValueError(f"fault magnitude must be finite, got {m!r}")
        if self.mode == "offset":
            if m is None:
                raise ValueError("offset fault needs a magnitude δ")
            if not -math.pi < m < math.pi:
                raise ValueError(f"offset {math.degrees(m):.1f}° outside (-180°, 180°)")
        if self.mode == "imprecise":
            if m is None:
                raise ValueError("imprecise fault needs a bound m")
            if m <= 0:
                raise ValueError(f"imprecision bound must be > 0, got {math.degrees(m):.1f}°")
            if m > math.radians(MAX_IMPRECISION_DEG) + 1e-12:
                raise ValueError(f"imprecision bound {math.degrees(m):g}° above {MAX_IMPRECISION_DEG:g}°")
        if self.mode == "frozen" and m is not None:
            check_frozen_angle(self, *joint_limits()[self.joint])
        if not math.isfinite(self.onset) or self.onset < 0:
            raise ValueError(f"fault onset must be a time ≥ 0 s, got {self.onset!r}")
        if self.onset > MAX_ONSET_S:
            raise ValueError(
                f"fault onset {self.onset:g} s is later than {MAX_ONSET_S:g} s: it would never fire"
            )

    @property
    def index(self) -> int:
        """0-based index of the joint in q."""
        return self.joint - 1

    def __str__(self) -> str:
        s = f"{self.mode}:{self.joint}"
        if self.magnitude is not None:
            s += f"@{math.degrees(self.magnitude):g}"
        if self.onset:
            s += f":t={self.onset:g}"
        return s


class FaultSet:
    """An immutable set of faults on distinct joints (empty = healthy)."""

    def __init__(self, faults: Iterable[Fault] = ()) -> None:
        items = tuple(faults)
        seen: set[int] = set()
        for f in items:
            if not isinstance(f, Fault):
                raise ValueError(f"FaultSet takes Fault objects, got {f!r}")
            if f.joint in seen:
                raise ValueError(f"duplicate faulty joint {f.joint}")
            seen.add(f.joint)
        self.faults: tuple[Fault, ...] = tuple(sorted(items, key=lambda f: f.joint))

    # --- construction ------------------------------------------------------------------------
    @classmethod
    def parse(cls, spec: str) -> FaultSet:
        """Parse ``frozen:2,5+offset:3@30``; 'none' (or 'healthy') is the healthy arm."""
        if not isinstance(spec, str):
            raise ValueError(f"fault spec must be a string, got {spec!r}")
        text = spec.strip()
        if not text:
            raise ValueError("empty fault spec; write 'none' for the healthy arm")
        if not text.isascii():
            raise ValueError(
                f"fault spec {spec!r} has non-ASCII characters (joints and angles are ASCII digits)"
            )
        if text in ("none", "healthy"):
            return cls()
        faults: list[Fault] = []
        for part in text.split("+"):
            faults.extend(_parse_part(part.strip(), spec))
        return cls(faults)

    @classmethod
    def sample(
        cls,
        mode: str,
        degree: int,
        rng: np.random.Generator,
        magnitude_deg: float | None = None,
        onset: float = 0.0,
    ) -> FaultSet:
        """`degree` distinct joints among 1..7 drawn by `rng`, all with the same mode."""
        if mode not in MODES:
            raise ValueError(f"unknown fault mode {mode!r}; expected one of {', '.join(MODES)}")
        if isinstance(degree, bool) or not isinstance(degree, (int, np.integer)) or not 1 <= degree <= 7:
            raise ValueError(f"fault degree must be 1..7, got {degree!r}")
        joints = sorted(int(j) for j in rng.choice(np.arange(1, 8), size=int(degree), replace=False))
        if magnitude_deg is None:
            magnitude_deg = DEFAULT_MAGNITUDE_DEG.get(mode)
        mag = None if magnitude_deg is None else math.radians(magnitude_deg)
        return cls(Fault(mode, j, mag, onset) for j in joints)  # type: ignore[arg-type]

    # --- queries -----------------------------------------------------------------------------
    @property
    def joints(self) -> list[int]:
        return [f.joint for f in self.faults]

    def of_mode(self, mode: str) -> list[Fault]:
        return [f for f in self.faults if f.mode == mode]

    def offset_vector(self, n: int) -> np.ndarray:
        """δ (rad) per joint of the offset faults, 0 elsewhere (n entries): links sit at encoder + δ."""
        out = np.zeros(n)
        for f in self.of_mode("offset"):
            out[f.index] = f.magnitude
        return out

    def __iter__(self) -> Iterator[Fault]:
        return iter(self.faults)

    def __len__(self) -> int:
        return len(self.faults)

    def __bool__(self) -> bool:
        return bool(self.faults)

    def __eq__(self, other: object) -> bool:
        return isinstance(other, FaultSet) and self.faults == other.faults

    def __hash__(self) -> int:
        return hash(self.faults)

    def __str__(self) -> str:
        return "+".join(str(f) for f in self.faults) or "none"

    def __repr__(self) -> str:
        return f"FaultSet.parse({str(self)!r})"


def _parse_part(part: str, spec: str) -> list[Fault]:
    mode, sep, rest = part.partition(":")
    mode = mode.strip()
    if mode not in MODES:
        raise ValueError(f"unknown fault mode {mode!r} in {spec!r}; expected one of {', '.join(MODES)}")
    if not sep or not rest:
        raise ValueError(f"fault {part!r} names no joints (expected e.g. {mode}:2,5)")
    onset = 0.0
    body, _, tail = rest.partition(":")
    if tail:
        if not tail.startswith("t="):
            raise ValueError(f"bad onset {tail!r} in {spec!r} (expected :t=SECONDS)")
        onset = _number(tail[2:], "onset", spec)
    joints_text, at, mag_text = body.partition("@")
    if at and not mag_text.strip():
        raise ValueError(f"empty magnitude after '@' in {part!r}")
    magnitude_deg = _number(mag_text, "magnitude", spec) if at else DEFAULT_MAGNITUDE_DEG.get(mode)
    magnitude = None if magnitude_deg is None else math.radians(magnitude_deg)
    joints = []
    for tok in joints_text.split(","):
        tok = tok.strip()
        try:
            joints.append(int(tok))
        except ValueError:
            raise ValueError(f"bad joint {tok!r} in {spec!r}; joints are integers 1..7") from None
    return [Fault(mode, j, magnitude, onset) for j in joints]  # type: ignore[arg-type]


def _number(text: str, what: str, spec: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise ValueError(f"bad {what} {text!r} in {spec!r}") from None
    if not math.isfinite(value):
        raise ValueError(f"bad {what} {text!r} in {spec!r}")
    return value
