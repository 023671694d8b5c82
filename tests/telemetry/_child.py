"""Child process for the termination tests: opens a recorder, logs in a loop until stopped.

Usage: python -m tests.telemetry._child <out.rrd> <mode>, mode in {sigterm, nohandler, sigint}.
Prints "ready" once the first ticks are logged.
"""

from __future__ import annotations

import sys
import time

import numpy as np

from app.telemetry import RerunRecorder, install_termination_handler


def main() -> None:
    out, mode = sys.argv[1], sys.argv[2]
    rec = RerunRecorder(out, world_name="child", seed=0, flush_interval_s=0.2)
    if mode == "sigterm":
        install_termination_handler(rec.close)
    try:
        tick = 0
        while True:
            rec.set_time(tick, tick / 30.0)
            rec.log_scalar("loop/value", np.sin(tick / 10.0))
            rec.log_points("points", np.random.default_rng(tick).normal(size=(20, 3)))
            rec.log_text("child", f"tick {tick}")
            if tick == 5:
                print("ready", flush=True)
            tick += 1
            time.sleep(0.005)
    finally:
        rec.close()


if __name__ == "__main__":
    main()
