"""Time one control period of the Dynamixel plant on the emulated bus (JSON on stdout).

The emulator answers over a pseudo-terminal, so this measures the driver and the SDK's packet
handling (eight protocol 1.0 reads of registers 36–43 and one sync write per period), not UART
wire time: at 1 Mbps a 14-byte status packet takes 0.14 ms on the wire, and a USB adapter adds its
latency timer per read (16 ms by default on Linux, 1 ms once `hardware scan` has set it).
"""

from __future__ import annotations

import json
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))

from dynamixel_emulator import paper_arm_bus  # noqa: E402

from bpm_control.hardware import DynamixelPlant  # noqa: E402
from bpm_control.sim import HOME, Command  # noqa: E402


def main(periods: int = 200) -> dict:
    bus = paper_arm_bus()
    try:
        plant = DynamixelPlant(bus.port, realtime=False)
        plant.reset()
        times = []
        for _ in range(periods):
            plant.apply(Command(q_des=HOME, dq_des=np.full(8, 1.0)))
            t = time.perf_counter()
            plant.step()
            times.append(time.perf_counter() - t)
        plant.close()
    finally:
        bus.close()
    us = 1e6 * np.array(times)
    return {
        "bus_period": {
            "median_us": float(np.median(us)),
            "p99_us": float(np.percentile(us, 99)),
            "periods": periods,
            "servos": 8,
            "baudrate": 1_000_000,
            "transport": "pty emulator",
        }
    }


if __name__ == "__main__":
    print(json.dumps(main(), indent=1))
