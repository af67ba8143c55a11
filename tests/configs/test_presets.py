"""Every run preset in configs/online parses into an OnlineConfig with the paper's values."""

import json
from pathlib import Path

import draccus
import pytest

import lerobot_modem  # noqa: F401
from lerobot_modem.online.config import OnlineConfig

PRESETS = sorted((Path(__file__).resolve().parents[2] / "configs" / "online").glob("*.json"))


def test_there_is_a_preset_per_task():
    names = {p.stem for p in PRESETS}
    assert {"planar_push", "incline_push", "bin_pick", "in_hand_reorient"} <= names


@pytest.mark.parametrize("path", PRESETS, ids=lambda p: p.stem)
def test_preset_parses(path):
    with draccus.config_type("json"):
        cfg = draccus.parse(OnlineConfig, str(path), args=[])
    cfg.validate()
    raw = json.loads(path.read_text())
    assert cfg.env.type == raw["env"]["type"] and cfg.policy.type == "modem_v2"
    assert cfg.env.cameras == raw["env"]["cameras"]
    in_hand = "in_hand" in path.stem
    assert cfg.policy.seed_steps == (7500 if in_hand else 5000)
    assert cfg.policy.agency_ramp_steps == (25_000 if "incline" in path.stem else 100_000)
