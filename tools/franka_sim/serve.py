"""Run franka-sim's FCI server (arm on TCP 1337 + UDP state, gripper on 1338) on 127.0.0.1 only.

franka-sim's own CLI binds 0.0.0.0 in single-arm mode; tests must never listen beyond loopback.
Strict mode (the default) enforces the FCI motion limits and communication constraints, so a
discontinuous command raises a reflex exactly as on the real robot and our recovery path runs.
SIGTERM ends the process at once (the server's threads would otherwise keep it alive).

The server also exits by itself when the process that started it is gone (a test run killed
before its teardown must not leave a simulator holding the fixed ports).

Env: FR3_MJCF (required offline: the model from build_model.py), FRANKA_SIM_STRICT=0|1.
"""

from __future__ import annotations

import logging
import os
import signal
import threading
import time

from franka_sim import FrankaSimServer


def exit_with_parent(poll_s: float = 0.5) -> None:
    parent = os.getppid()

    def watch() -> None:
        while os.getppid() == parent:
            time.sleep(poll_s)
        os._exit(0)

    threading.Thread(target=watch, daemon=True, name="exit-with-parent").start()


def main() -> None:
    logging.basicConfig(level=logging.WARNING, format="%(asctime)s %(levelname)s %(name)s: %(message)s")
    signal.signal(signal.SIGTERM, lambda *_: os._exit(0))
    if not os.environ.get("FR3_MJCF"):
        raise SystemExit("FR3_MJCF must point at the arm model built by tools/franka_sim/build_model.py")
    exit_with_parent()
    try:  # the simulator stands in for the robot's real-time controller: serve its 1 kHz loop first
        os.nice(-10)
    except PermissionError:
        logging.warning("could not raise the simulator's priority; expect timing jitter under load")
    strict = os.environ.get("FRANKA_SIM_STRICT", "1") == "1"
    server = FrankaSimServer(
        host="127.0.0.1",
        enable_gripper=True,
        enforce_motion_limits=strict,
        enforce_comm_constraints=strict,
    )
    server.start()


if __name__ == "__main__":
    main()
