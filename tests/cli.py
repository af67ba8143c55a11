"""Running the installed console scripts (lerobot-record, lerobot-replay, ...) as a user would."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

BIN = Path(sys.executable).parent
CHECKOUT = Path(__file__).resolve().parents[1]


def checkout_env(tmp_path: Path) -> dict[str, str]:
    """This checkout first on the path (the installed plugin may point elsewhere; the tests' own
    robot and teleoperator types import from `tests`), no network, LeRobot's caches in tmp_path."""
    path = os.pathsep.join(p for p in (str(CHECKOUT), os.environ.get("PYTHONPATH")) if p)
    return {
        "PYTHONPATH": path,
        "HF_LEROBOT_HOME": str(tmp_path / "hf_lerobot"),
        "HF_LEROBOT_CALIBRATION": str(tmp_path / "calibration"),
    }


def run_cli(
    name: str, *args: str, env: dict | None = None, timeout: float = 300
) -> subprocess.CompletedProcess:
    """`name args...` from the venv's bin, offline, no stdin (LeRobot's recorders read keys), output
    captured; `env` adds to (or overrides) this process's environment."""
    environment = {
        **os.environ,
        "HF_HUB_OFFLINE": "1",
        "MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl"),
        **(env or {}),
    }
    return subprocess.run(
        [str(BIN / name), *args],
        env=environment,
        capture_output=True,
        text=True,
        timeout=timeout,
        stdin=subprocess.DEVNULL,
    )
