"""What an installed wheel holds: the package data the code reads at run time."""

import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

from lerobot_modem.datasets import CARDS_DIR, card_path

CHECKOUT = Path(__file__).resolve().parents[1]


def test_the_cards_are_read_from_inside_the_package():
    import lerobot_modem

    assert CARDS_DIR.parent == Path(lerobot_modem.__file__).parent
    assert card_path("online").is_file() and card_path("planar_push").is_file()


@pytest.mark.slow
def test_the_wheel_ships_the_dataset_cards_the_mjcf_scenes_and_the_kernels_source(tmp_path):
    # built from a copy of the sources, so no build/ folder lands in the checkout
    source = tmp_path / "src"
    ignore = shutil.ignore_patterns("__pycache__", "*.egg-info", "build")
    for name in ("lerobot_modem", "lerobot_policy_modem_v2"):
        shutil.copytree(CHECKOUT / name, source / name, ignore=ignore)
    for name in ("pyproject.toml", "README.md"):
        shutil.copy(CHECKOUT / name, source / name)
    built = subprocess.run(
        [sys.executable, "-m", "pip", "wheel", "--no-deps", "--no-build-isolation", "-q", "-w", str(tmp_path), str(source)],
        capture_output=True, text=True, timeout=300,
    )  # fmt: skip
    assert built.returncode == 0, built.stderr[-3000:]
    (wheel,) = tmp_path.glob("lerobot_policy_modem_v2-*.whl")
    names = set(zipfile.ZipFile(wheel).namelist())
    for task in ("planar_push", "incline_push", "bin_pick", "in_hand_reorient", "online"):
        assert f"lerobot_modem/datasets_cards/{task}/README.md" in names, task
    assert any(n.startswith("lerobot_modem/envs/") and n.endswith(".xml") for n in names)
    assert "lerobot_modem/policy/kernels/planner_ops.cpp" in names
