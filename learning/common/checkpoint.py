"""Atomic checkpoint files with a checksum, loaded with weights_only=True.

Layout: one header line `bpm-checkpoint sha256 <hex>` then torch.save's bytes; the digest covers the
bytes after the header, so a flipped byte anywhere in them is caught before unpickling. A file
without the header (written before it existed) is checked against `sha256` when the caller knows its
digest (the shipped π0), else loaded as it is, like any torch file.
"""

from __future__ import annotations

import hashlib
import io
from pathlib import Path

import torch

from bpm_control.learning.common.files import atomic_write

HEADER = b"bpm-checkpoint sha256 "


def save_atomic(obj: dict, path: str | Path) -> None:
    """torch.save `obj` to `path` atomically, behind a checksum header."""
    buffer = io.BytesIO()
    torch.save(obj, buffer)
    payload = buffer.getvalue()
    digest = hashlib.sha256(payload).hexdigest().encode()
    atomic_write(path, lambda f: f.write(HEADER + digest + b"\n" + payload))


def load_checkpoint(path: str | Path, kind: str, sha256: str | None = None) -> dict:
    """Load a checkpoint written by save_atomic, checking its checksum and that it is of `kind`.

    `sha256`: the expected digest of a file without a header (of the whole file)."""
    path = Path(path)
    if not path.is_file():
        raise ValueError(f"checkpoint not found: {str(path)!r}")
    data = path.read_bytes()
    if data.startswith(HEADER):
        line, _, payload = data.partition(b"\n")
        recorded = line[len(HEADER) :].decode(errors="replace")
        if hashlib.sha256(payload).hexdigest() != recorded:
            raise ValueError(f"corrupt or unreadable checkpoint {str(path)!r}: it fails its checksum")
    else:
        if sha256 is not None and hashlib.sha256(data).hexdigest() != sha256:
            raise ValueError(f"corrupt or unreadable checkpoint {str(path)!r}: it fails its checksum")
        payload = data
    try:
        obj = torch.load(io.BytesIO(payload), map_location="cpu", weights_only=True)
    except Exception as exc:  # noqa: BLE001 — any unpickling failure means the file is unusable
        raise ValueError(f"corrupt or unreadable checkpoint {str(path)!r}: {exc}") from exc
    if not isinstance(obj, dict) or obj.get("kind") != kind:
        found = obj.get("kind") if isinstance(obj, dict) else type(obj).__name__
        raise ValueError(f"checkpoint {str(path)!r} is not a {kind} checkpoint (found {found!r})")
    return obj
