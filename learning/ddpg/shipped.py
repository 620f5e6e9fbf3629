"""The shipped π0 (pretrained on the healthy arm) with its behaviour ensemble."""

from __future__ import annotations

from importlib import resources
from pathlib import Path

from bpm_control.learning.ddpg.ddpg import DDPG

PRETRAINED_FILE = "pi0.pt"
# pi0.pt predates checksum headers: its digest is recorded here and verified at every load
PRETRAINED_SHA256 = "cfff01569f6b735099e74324aeb9761e53c8a37c8af44b4c47a401af6706b9c9"


def pretrained_path() -> Path:
    return Path(str(resources.files("bpm_control.learning.ddpg") / "data" / PRETRAINED_FILE))


def load_pretrained(path: str | Path | None = None) -> DDPG:
    """π0 ready to act (`.act(obs)`), its critic Q0, and `.state.ensemble` (K actor/critic snapshots)."""
    return DDPG.load(pretrained_path() if path is None else path, sha256=PRETRAINED_SHA256)
