"""Optional TensorBoard scalars: each finished episode's numbers, written while training goes on."""

from __future__ import annotations

import math
from numbers import Real
from pathlib import Path
from typing import Any


class Scalars:
    """TensorBoard scalars under `log_dir` (torch's SummaryWriter), or nothing when `log_dir` is
    None. The package is optional (the `tensorboard` extra): asking for a directory without it is
    one clear error, raised here, before any work."""

    def __init__(self, log_dir: str | Path | None) -> None:
        self.log_dir = None if log_dir is None else Path(log_dir)
        self._writer: Any = None
        if self.log_dir is None:
            return
        try:
            from torch.utils.tensorboard import SummaryWriter
        except ImportError as error:
            raise ValueError(
                f"--tensorboard {str(log_dir)!r}: the tensorboard package is not installed "
                "(pip install 'bpm_control[tensorboard]')"
            ) from error
        if self.log_dir.exists() and not self.log_dir.is_dir():
            raise ValueError(f"--tensorboard {str(log_dir)!r} is a file, not a directory")
        self._writer = SummaryWriter(str(self.log_dir))

    @property
    def enabled(self) -> bool:
        """Whether anything is written."""
        return self._writer is not None

    def record(self, prefix: str, values: dict, step: int) -> list[str]:
        """Every finite number (and bool, as 0/1) of `values` as `prefix/name` at `step`; a list of
        numbers as `prefix/name/i`. Strings, None and the like are skipped. Returns the tags written."""
        if self._writer is None:
            return []
        tags = []
        for name, value in values.items():
            items = (
                [(f"{name}/{i}", v) for i, v in enumerate(value)]
                if isinstance(value, list | tuple)
                else [(name, value)]
            )
            for tag, v in items:
                if isinstance(v, bool | Real) and math.isfinite(float(v)):
                    self._writer.add_scalar(f"{prefix}/{tag}", float(v), step)
                    tags.append(f"{prefix}/{tag}")
        return tags

    def flush(self) -> None:
        """Write what is buffered to disk."""
        if self._writer is not None:
            self._writer.flush()

    def close(self) -> None:
        """Flush and close the event file."""
        if self._writer is not None:
            self._writer.close()
            self._writer = None

    def __enter__(self) -> Scalars:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
