"""franka-sim on 127.0.0.1 for the tests: its own venv, the offline model, stopped by PID.

`FrankaSim.start()` builds the venv on first use (tools/franka_sim/sim_venv.py, PyPI only), starts
tools/franka_sim/serve.py (strict limits: reflexes and recovery are real) as a child process,
waits for a real FCI handshake (franka-sim-check), and `stop()` sends SIGTERM to that PID.
Ports 1337/1338 are fixed by libfranka, so one simulator serves the whole session and the tests
using it run serially. FRANKA_SIM_VENV overrides where the venv lives.
"""

from __future__ import annotations

import json
import os
import signal
import socket
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]
HOST = "127.0.0.1"
PORTS = (1337, 1338)


def port_open(host: str, port: int) -> bool:
    with socket.socket() as sock:
        sock.settimeout(0.2)
        return sock.connect_ex((host, port)) == 0


class FrankaSim:
    def __init__(self, log_dir: Path) -> None:
        self.log_path = log_dir / "franka_sim.log"
        self.process: subprocess.Popen | None = None

    def start(self) -> str:
        busy = [p for p in PORTS if port_open(HOST, p)]
        if busy:
            raise RuntimeError(
                f"ports {busy} on {HOST} are already in use (another franka-sim?); stop it first"
            )
        venv_dir = Path(os.environ.get("FRANKA_SIM_VENV", REPO / "tools" / "franka_sim" / ".venv"))
        built = subprocess.run(
            [sys.executable, str(REPO / "tools" / "franka_sim" / "sim_venv.py"), str(venv_dir)],
            check=True,
            capture_output=True,
            text=True,
        )
        paths = json.loads(built.stdout.strip().splitlines()[-1])
        env = {**os.environ, "FR3_MJCF": paths["model"], "FRANKA_SIM_STRICT": "1"}
        with open(self.log_path, "wb") as log:
            self.process = subprocess.Popen(
                [paths["python"], paths["serve"]], env=env, stdout=log, stderr=subprocess.STDOUT
            )
        check = subprocess.run(
            [paths["check"], "--host", HOST, "--port", str(PORTS[0]), "--timeout", "60"],
            capture_output=True,
            text=True,
        )
        if check.returncode != 0 or self.process.poll() is not None:
            self.stop()
            raise RuntimeError(
                f"franka-sim did not come up ({check.stdout}{check.stderr}); log:\n{self.log_path.read_text()}"
            )
        return HOST

    def stop(self) -> None:
        process, self.process = self.process, None
        if process is None or process.poll() is not None:
            return
        os.kill(process.pid, signal.SIGTERM)
        try:
            process.wait(timeout=10)
        except subprocess.TimeoutExpired:
            os.kill(process.pid, signal.SIGKILL)
            process.wait(timeout=10)


_shared: dict = {"sim": None, "users": 0}


@pytest.fixture(scope="session")
def franka_sim_host(tmp_path_factory):
    """franka-sim on 127.0.0.1 for the whole session, stopped by PID at the end.

    Test folders that need it import this fixture into their conftest; pytest then holds one
    fixture per folder, and the use count makes them share one simulator (the ports are fixed).
    """
    if _shared["users"] == 0:
        sim = FrankaSim(tmp_path_factory.mktemp("franka_sim"))
        # (libfranka itself raises the connecting thread to SCHED_FIFO where it may, and serve.py
        # raises the simulator's priority; nothing else to do here.)
        sim.start()
        _shared["sim"] = sim
    _shared["users"] += 1
    try:
        yield HOST
    finally:
        _shared["users"] -= 1
        if _shared["users"] == 0:
            _shared["sim"].stop()
            _shared["sim"] = None
