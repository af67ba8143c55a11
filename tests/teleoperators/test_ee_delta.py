"""modem_ee_delta: a delta EE teleoperator (gamepad-shaped) integrated into our absolute action."""

from __future__ import annotations

import math
from dataclasses import dataclass

import draccus
import numpy as np
import pytest
from lerobot.teleoperators.config import TeleoperatorConfig

from lerobot_modem.control import action_space_for, unnormalise_action
from lerobot_modem.robots import live
from lerobot_modem.teleoperators import ModemEEDelta, ModemEEDeltaConfig
from tests.teleoperators.config_fake_deltas import FakeDeltasConfig
from tests.teleoperators.fake_deltas import FakeDeltas
from tests.teleoperators.test_scripted_expert import RecordingRobot

SPEC = action_space_for("bin_pick")


@pytest.fixture
def robot():
    stand_in = RecordingRobot()  # TCP at (0.5, 0, 1.04), yaw pi/4
    live.register(stand_in)
    yield stand_in
    live.unregister(stand_in)


def run(script, steps: int) -> list:
    source = FakeDeltas(FakeDeltasConfig(script=script))
    teleop = ModemEEDelta(ModemEEDeltaConfig(source_type="modem_test_deltas", step_m=0.01), source=source)
    teleop.connect()
    try:
        return [unnormalise_action(np.array(list(teleop.get_action().values())), SPEC) for _ in range(steps)]
    finally:
        teleop.disconnect()


def test_deltas_move_the_absolute_target_from_the_measured_tcp(robot):
    commands = run([[1.0, 0.0, 0.0, 1.0], [1.0, -1.0, 0.0, 0.0], [0.0, 0.0, -1.0, 1.0]], 4)
    assert np.allclose(commands[0].position, [0.51, 0.0, 1.04])
    assert np.allclose(commands[1].position, [0.52, -0.01, 1.04])
    assert np.allclose(commands[3].position, [0.52, -0.01, 1.02])  # the last delta repeats
    assert [c.gripper for c in commands] == [0.0, 1.0, 1.0, 1.0]  # closed by "0", kept by "1"
    assert all(abs(c.yaw - math.pi / 4) < 1e-6 for c in commands)


def test_target_stays_inside_the_workspace(robot):
    commands = run([[0.0, 0.0, 1.0, 2.0]], 40)  # hold "up" for 40 steps: 40 cm above the start
    assert commands[-1].position[2] == pytest.approx(SPEC.position_high[2])
    assert commands[-1].gripper == 0.0


@dataclass
class RecordLikeConfig:
    teleop: TeleoperatorConfig  # as lerobot-record's RecordConfig holds it


def test_cli_builds_the_source_teleoperator():
    cfg = draccus.parse(
        RecordLikeConfig,
        args=[
            "--teleop.type=modem_ee_delta",
            "--teleop.source_type=modem_test_deltas",
            "--teleop.step_m=0.02",
            "--teleop.task=planar_push",
        ],
    ).teleop
    assert isinstance(cfg, ModemEEDeltaConfig) and cfg.step_m == 0.02 and cfg.task == "planar_push"
    teleop = ModemEEDelta(cfg)
    assert isinstance(teleop.source, FakeDeltas)
    assert list(teleop.action_features) == ["x", "y", "z", "yaw_cos", "yaw_sin"]
    with pytest.raises(ValueError, match="step_m must be in"):
        ModemEEDeltaConfig(source_type="modem_test_deltas", step_m=0.5)
    with pytest.raises(ValueError, match="source_type must be a registered teleoperator type"):
        ModemEEDeltaConfig(source_type="joystick9000")
