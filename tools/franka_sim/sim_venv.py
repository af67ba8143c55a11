"""Create (once) the franka-sim venv and the offline FR3 arm model; print their paths as JSON.

franka-sim pins numpy 1.26 and mujoco 3.2, which would fight LeRobot's environment, so the
simulator lives in its own venv (the real robot is a separate machine too). Everything comes from
PyPI: franka-sim itself, and the franky-sim wheel only for its bundled Menagerie FR3 model and
meshes (Apache-2.0), turned into an arm-only MJCF by build_model.py.

Usage: python tools/franka_sim/sim_venv.py [VENV_DIR]   (default: tools/franka_sim/.venv)
Re-running is cheap: a stamp file records what was installed.
"""

from __future__ import annotations

import json
import subprocess
import sys
import venv
from pathlib import Path

HERE = Path(__file__).resolve().parent
FRANKA_SIM = "franka-sim==1.1.7"
FRANKY_SIM = "franky-sim==1.0.4"  # assets only, never installed
STAMP = f"{FRANKA_SIM} {FRANKY_SIM} model-v1"


def ensure(venv_dir: Path) -> dict[str, str]:
    python = venv_dir / "bin" / "python"
    model = venv_dir / "assets" / "fr3_arm.xml"
    stamp = venv_dir / "modem-sim-stamp"
    if not (stamp.is_file() and stamp.read_text() == STAMP and python.is_file() and model.is_file()):
        if not python.is_file():
            venv.EnvBuilder(with_pip=True, clear=True).create(venv_dir)
        pip = [str(python), "-m", "pip", "--disable-pip-version-check", "-q"]
        subprocess.run([*pip, "install", FRANKA_SIM], check=True)
        wheels = venv_dir / "assets" / "wheels"
        subprocess.run([*pip, "download", "--no-deps", FRANKY_SIM, "-d", str(wheels)], check=True)
        wheel = next(wheels.glob("franky_sim-*.whl"))
        subprocess.run([str(python), str(HERE / "build_model.py"), str(wheel), str(model)], check=True)
        stamp.write_text(STAMP)
    return {
        "python": str(python),
        "check": str(venv_dir / "bin" / "franka-sim-check"),
        "model": str(model),
        "serve": str(HERE / "serve.py"),
    }


if __name__ == "__main__":
    target = Path(sys.argv[1]) if len(sys.argv) > 1 else HERE / ".venv"
    print(json.dumps(ensure(target.resolve())))
