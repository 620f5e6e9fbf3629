"""Where a result came from: the package and its commit, the libraries, the machine, the time.

Every output people compare across machines or commits (the bench JSON, reports) carries this, so a
number can be traced to the code and the hardware that gave it.
"""

from __future__ import annotations

import os
import platform
import subprocess
from datetime import UTC, datetime
from importlib import metadata
from pathlib import Path

KEY_PACKAGES = ("numpy", "torch", "pin", "dartpy", "qpsolvers", "daqp", "coal", "gymnasium")
GIT_TIMEOUT_S = 5.0


def package_versions(names: tuple[str, ...] = KEY_PACKAGES) -> dict[str, str | None]:
    """Installed distribution versions (None for one that is not installed)."""
    out: dict[str, str | None] = {}
    for name in names:
        try:
            out[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            out[name] = None
    return out


def git_state(directory: Path | None = None) -> dict[str, str | bool | None]:
    """The commit of the source tree this package runs from and whether it has uncommitted changes
    (None for both outside a git checkout, e.g. an installed wheel)."""
    where = directory if directory is not None else Path(__file__).resolve().parent.parent

    def git(*args: str) -> str | None:
        try:
            done = subprocess.run(
                ["git", *args], cwd=where, capture_output=True, text=True, timeout=GIT_TIMEOUT_S, check=False
            )
        except (OSError, subprocess.SubprocessError):
            return None
        return done.stdout.strip() if done.returncode == 0 else None

    commit = git("rev-parse", "HEAD")
    if commit is None:
        return {"commit": None, "dirty": None}
    status = git("status", "--porcelain", "--untracked-files=no")
    return {"commit": commit, "dirty": None if status is None else bool(status)}


def cpu_model() -> str:
    """The CPU's model name (from /proc/cpuinfo on Linux, else what the platform module says)."""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def now_utc() -> str:
    """The current time, ISO 8601 in UTC."""
    return datetime.now(UTC).isoformat(timespec="seconds")


def provenance(started: str | None = None) -> dict:
    """The package version, its git commit and dirty flag, Python and key library versions, the CPU
    model and core count, and the start (given, or now) and end (now) times."""
    from bpm_control import __version__

    return {
        "package_version": __version__,
        **git_state(),
        "python": platform.python_version(),
        "packages": package_versions(),
        "cpu_model": cpu_model(),
        "cpu_cores": os.cpu_count(),
        "started_utc": started or now_utc(),
        "ended_utc": now_utc(),
    }
