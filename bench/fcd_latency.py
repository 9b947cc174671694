"""FCD link latency on the emulator: SET_FORCE sent -> confirming telemetry received.

Prints JSON (wall-clock milliseconds over the pty; a real 115200 baud UART adds
about 4 ms per 40-byte telemetry frame).
"""

from __future__ import annotations

import json
import time

import numpy as np

from deploy.fcd import FcdDriver, FcdEmulator


def main(n: int = 200) -> None:
    latencies = []
    with FcdEmulator(noise_N=0.0) as emu, FcdDriver(emu.port) as drv:
        drv.arm()
        for i in range(n):
            t0 = time.perf_counter()
            drv.set_force(10.0 + (i % 2))
            latencies.append((time.perf_counter() - t0) * 1e3)
        rate = len(drv.history()) / max(1e-9, drv.history()[-1].t_device_s - drv.history()[0].t_device_s)
    ms = np.asarray(latencies)
    print(json.dumps({
        "bench": "fcd_latency",
        "commands": n,
        "ack_ms_median": round(float(np.median(ms)), 3),
        "ack_ms_p95": round(float(np.percentile(ms, 95)), 3),
        "ack_ms_max": round(float(ms.max()), 3),
        "telemetry_hz": round(rate, 1),
    }))


if __name__ == "__main__":
    main()
