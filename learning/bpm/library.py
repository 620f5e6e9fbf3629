"""The prior library: policies pretrained (from π0) on arms with one known fault, and adapted
policies kept from earlier runs ("past policy updates as prior distributions").

A library is a directory with one `index.json` and one policy file per prior. The index records how
each prior was made (fault, steps, seed, source, wall time, checksum of the file), so a rebuild with
other settings is refused instead of mixing priors of two recipes.
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import asdict, dataclass
from pathlib import Path

from bpm_control.learning.common.files import atomic_write
from bpm_control.learning.ddpg.ddpg import DDPG
from bpm_control.models import FaultSet
from bpm_control.models.faults import check_modes

INDEX = "index.json"
INDEX_VERSION = 1


@dataclass(frozen=True)
class PriorEntry:
    name: str  # file stem, e.g. "offset-3"
    faults: str  # the fault spec it was trained on
    source: str  # "pretrained" (from π0 on that fault) or "run" (an adapted policy)
    steps: int  # env steps of its pretraining (0 for a run)
    seed: int
    sha256: str  # of its policy file
    wall_s: float  # time its pretraining took (counted in the campaign's cost)

    @property
    def key(self) -> tuple[str, tuple[int, ...]]:
        """(mode, joints): what leave-one-out compares."""
        return fault_key(FaultSet.parse(self.faults))


def fault_key(faults: FaultSet) -> tuple[str, tuple[int, ...]]:
    return ("+".join(sorted({f.mode for f in faults})) or "none", tuple(sorted(faults.joints)))


def single_joint_faults(modes: list[str], joints: list[int]) -> list[str]:
    """One fault spec per (mode, joint), at the modes' default magnitudes."""
    check_modes(modes)
    for j in joints:
        if not 1 <= j <= 7:
            raise ValueError(f"library joints must be 1..7, got {j}")
    return [str(FaultSet.parse(f"{m}:{j}")) for m in modes for j in joints]


def prior_name(faults: str) -> str:
    """A file-safe name for a fault spec: 'offset:3@45' → 'offset-3-45'."""
    return faults.replace(":", "-").replace("@", "-").replace(",", "_").replace("+", "p").replace(".", "p")


def sha256_of(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


class PriorLibrary:
    """The index of a library directory (read, extended, written atomically)."""

    def __init__(self, directory: str | Path) -> None:
        self.directory = Path(directory)
        self.entries: dict[str, PriorEntry] = {}
        path = self.directory / INDEX
        if path.exists():
            try:
                data = json.loads(path.read_text())
                self.entries = {e["name"]: PriorEntry(**e) for e in data["priors"]}
            except (json.JSONDecodeError, KeyError, TypeError) as exc:
                raise ValueError(f"{str(path)!r} is not a prior-library index: {exc}") from exc

    def __len__(self) -> int:
        return len(self.entries)

    def path_of(self, entry: PriorEntry) -> Path:
        return self.directory / f"{entry.name}.pt"

    def add(self, entry: PriorEntry) -> None:
        self.entries[entry.name] = entry
        self.write()

    def write(self) -> None:
        data = {
            "version": INDEX_VERSION,
            "priors": [asdict(e) for e in sorted(self.entries.values(), key=lambda e: e.name)],
        }
        atomic_write(self.directory / INDEX, lambda f: f.write(json.dumps(data, indent=1).encode()))

    def check_recipe(self, faults: str, steps: int, seed: int) -> bool:
        """True when `faults` is already built with these settings; one error when with others."""
        entry = self.entries.get(prior_name(faults))
        if entry is None:
            return False
        if (entry.steps, entry.seed) != (steps, seed):
            raise ValueError(
                f"library {str(self.directory)!r} holds {faults!r} built with steps={entry.steps}, "
                f"seed={entry.seed}, not steps={steps}, seed={seed}; use another directory"
            )
        return True

    def select(self, leave_out: FaultSet | None = None) -> list[PriorEntry]:
        """The entries, minus those trained on `leave_out`'s (mode, joint set) (leave-one-out)."""
        excluded = fault_key(leave_out) if leave_out else None
        return [e for name, e in sorted(self.entries.items()) if e.key != excluded]

    def load(self, entries: list[PriorEntry]) -> list[DDPG]:
        """The priors' policies, each checked against the checksum in the index."""
        out = []
        for e in entries:
            path = self.path_of(e)
            if not path.exists():
                raise ValueError(f"library prior {e.name!r} is in the index but {str(path)!r} is missing")
            digest = sha256_of(path)
            if digest != e.sha256:
                raise ValueError(
                    f"library prior {str(path)!r} has sha256 {digest[:12]}…, the index says {e.sha256[:12]}…"
                )
            out.append(DDPG.load(path))
        return out
