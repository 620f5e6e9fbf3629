"""Atomic checkpoint files (temp file + rename) loaded with weights_only=True."""
from __future__ import annotations

from pathlib import Path

import torch

from bpm_control.learning.common.files import atomic_write


def save_atomic(obj: dict, path: str | Path) -> None:
    atomic_write(path, lambda f: torch.save(obj, f))


def load_checkpoint(path: str | Path, kind: str) -> dict:
    """Load a checkpoint written by save_atomic, checking it is of the expected `kind`."""
    path = Path(path)
    if not path.is_file():
        raise ValueError(f"checkpoint not found: {str(path)!r}")
    try:
        obj = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as exc:  # noqa: BLE001 — any unpickling failure means the file is unusable
        raise ValueError(f"corrupt or unreadable checkpoint {str(path)!r}: {exc}") from exc
    if not isinstance(obj, dict) or obj.get("kind") != kind:
        found = obj.get("kind") if isinstance(obj, dict) else type(obj).__name__
        raise ValueError(f"checkpoint {str(path)!r} is not a {kind} checkpoint (found {found!r})")
    return obj
