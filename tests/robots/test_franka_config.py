"""modem_franka without a simulator: config validation, features, and an unreachable robot."""

from __future__ import annotations

import pytest

from lerobot_modem.robots import PROPRIOCEPTION_NAMES, ModemFranka, ModemFrankaConfig
from tests.robots.franka_sim import HOST, port_open


def test_features_match_the_simulated_tasks(tmp_path):
    robot = ModemFranka(ModemFrankaConfig(task="planar_push", calibration_dir=tmp_path))
    assert list(robot.action_features) == ["x", "y", "z", "yaw_cos", "yaw_sin"]
    assert list(robot.observation_features) == list(PROPRIOCEPTION_NAMES) and len(PROPRIOCEPTION_NAMES) == 23
    assert robot.cameras == {} and not robot.is_connected and robot.is_calibrated
    assert ModemFrankaConfig().realtime == "enforce"  # strict unless a simulator is configured


@pytest.mark.parametrize(
    ("overrides", "message"),
    [
        ({"task": "stacking"}, "task must be one of"),
        ({"realtime": "off"}, "realtime must be one of"),
        ({"relative_dynamics_factor": 1.5}, "relative_dynamics_factor must be in \\(0, 1\\]"),
        ({"collision_torque_thresholds": [20.0] * 6}, "collision_torque_thresholds must be 7"),
        ({"collision_force_thresholds": [20.0] * 5 + [-1.0]}, "collision_force_thresholds must be 6"),
        ({"base_position": [0.0, 0.0]}, "base_position must be 3"),
        ({"home_joint_positions": [0.0] * 7}, "home_joint_positions must be 7 angles inside"),
        ({"gripper_force": 100.0}, "gripper_force must be in \\(0, 70\\]"),
        ({"max_consecutive_recoveries": -1}, "max_consecutive_recoveries must be >= 0"),
    ],
)
def test_bad_config_names_the_field(overrides, message):
    with pytest.raises(ValueError, match=message):
        ModemFrankaConfig(**overrides)


def test_unreachable_robot_fails_fast_with_what_to_check(tmp_path):
    if port_open(HOST, 1337):
        pytest.skip("a Franka simulator is listening on 127.0.0.1:1337; nothing is unreachable here")
    robot = ModemFranka(ModemFrankaConfig(robot_ip=HOST, realtime="ignore", calibration_dir=tmp_path))
    with pytest.raises(
        ConnectionError, match=r"(?s)unreachable on the FCI port 1337.*Ethernet.*FCI is activated"
    ):
        robot.connect()
    assert not robot.is_connected


def test_commands_before_connect_are_refused(tmp_path):
    from lerobot.utils.errors import DeviceNotConnectedError

    robot = ModemFranka(ModemFrankaConfig(calibration_dir=tmp_path))
    with pytest.raises(DeviceNotConnectedError, match="connect"):
        robot.get_observation()
    with pytest.raises(DeviceNotConnectedError, match="connect"):
        robot.send_action(dict.fromkeys(robot.action_features, 0.0))
