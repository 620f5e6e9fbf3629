"""How long each kind of work takes to stop on a signal, and what it leaves (JSON on stdout).

- the hardware demo on the emulated bus (`tests/dynamixel_emulator.py`), signalled at a random
  control period of its reach: seconds from the signal to the exit, exit code, servos left torqued on;
- `evaluate` with one worker and queued runs, SIGINT after the first run is recorded: seconds to
  exit, exit code, runs recorded of those planned;
- `pretrain`, SIGTERM a few seconds in: seconds to exit, exit code, whether the checkpoint exists.

    python scripts/stop_latency.py [--repeats 3] [--seed 0]
"""

from __future__ import annotations

import argparse
import json
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))

from dynamixel_emulator import paper_arm_bus  # noqa: E402

PYTHON_CLI = [sys.executable, "-m", "bpm_control.cli"]


def _wait_for(condition, timeout: float) -> None:
    deadline = time.monotonic() + timeout
    while not condition():
        if time.monotonic() > deadline:
            raise TimeoutError("the child never got there")
        time.sleep(0.01)


def _signal_and_time(child: subprocess.Popen, signum: int) -> tuple[float, int, str]:
    t = time.monotonic()
    child.send_signal(signum)
    _, err = child.communicate(timeout=60)
    return time.monotonic() - t, child.returncode, err.decode().strip()


def _cli(command: str) -> subprocess.Popen:
    """`bpm-control COMMAND` (a space-separated argument string) in a child process."""
    return subprocess.Popen(
        [*PYTHON_CLI, *command.split()], stdout=subprocess.PIPE, stderr=subprocess.PIPE, cwd=ROOT
    )


def hardware(signum: int, rng: np.random.Generator) -> dict:
    bus = paper_arm_bus()
    child = _cli(f"demo --plant dynamixel --port {bus.port} --seed 1")
    try:
        _wait_for(lambda: all(s.torque() for s in bus.servos.values()), 60)
        period = int(rng.integers(3, 30))
        _wait_for(lambda: sum(e[1] == "sync_write" for e in list(bus.log)) >= 8 * (3 + period), 60)
        seconds, code, line = _signal_and_time(child, signum)
    finally:
        if child.poll() is None:
            child.kill()
        bus.close()
    return {
        "signal": signal.Signals(signum).name,
        "period": period,
        "stop_s": seconds,
        "exit": code,
        "torqued_on_after": [sid for sid, s in bus.servos.items() if s.torque()],
        "line": line,
    }


def evaluate() -> dict:
    with tempfile.TemporaryDirectory() as out:
        report = Path(out) / "report.json"
        child = _cli(
            f"evaluate --modes frozen --degrees 1 --seeds 4 --methods pi0 --episodes 0 "
            f"--eval-episodes 3 --workers 1 --out {out} --json"
        )
        _wait_for(lambda: report.exists(), 120)
        seconds, code, line = _signal_and_time(child, signal.SIGINT)
        recorded = len(json.loads(report.read_text())["runs"])
    return {
        "signal": "SIGINT",
        "stop_s": seconds,
        "exit": code,
        "runs_recorded": recorded,
        "runs_planned": 4,
        "line": line,
    }


def pretrain() -> dict:
    with tempfile.TemporaryDirectory() as out:
        policy = Path(out) / "pi.pt"
        child = _cli(f"pretrain --steps 100000 --out {policy} --checkpoint-every 1000 --json")
        time.sleep(8.0)
        seconds, code, line = _signal_and_time(child, signal.SIGTERM)
        saved = (Path(out) / "pi.train.pt").is_file()
    return {"signal": "SIGTERM", "stop_s": seconds, "exit": code, "checkpoint_written": saved, "line": line}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=3, help="hardware stops per signal")
    parser.add_argument("--seed", type=int, default=0, help="draws the control period each signal comes at")
    args = parser.parse_args()
    rng = np.random.default_rng(args.seed)
    result = {
        "hardware_demo": [
            hardware(s, rng)
            for s in (signal.SIGTERM, signal.SIGHUP, signal.SIGINT)
            for _ in range(args.repeats)
        ],
        "evaluate": evaluate(),
        "pretrain": pretrain(),
    }
    print(json.dumps(result, indent=1))


if __name__ == "__main__":
    main()
