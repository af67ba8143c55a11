"""modem_franka_dmanus: franka-sim for the arm and the fake Dynamixel bus for the hand."""

from __future__ import annotations

import math
import os
import time

import numpy as np
import pytest

from lerobot_modem.control import action_space_for
from lerobot_modem.robots import DMANUS_MOTOR_IDS, ModemFrankaDManus, ModemFrankaDManusConfig
from tests.robots.fake_dynamixel import FakeDynamixelProcess
from tests.robots.helpers import JITTER_FAULTS, PERIOD, tcp
from tests.robots.test_dmanus import XM430_W350, wide_calibration, write_calibration_file

SPEC = action_space_for("in_hand_reorient")


@pytest.mark.filterwarnings("ignore:This process .* is multi-threaded:DeprecationWarning")
def test_arm_and_hand_as_one_robot(franka_sim_host, tmp_path):
    device = FakeDynamixelProcess(dict.fromkeys(DMANUS_MOTOR_IDS.values(), XM430_W350))
    write_calibration_file(tmp_path, "rig", wide_calibration())
    config = ModemFrankaDManusConfig(
        id="rig",
        calibration_dir=tmp_path,
        robot_ip=franka_sim_host,
        realtime="ignore",
        ee_to_tcp_translation=[0.0, 0.0, 0.2104],
        ee_to_tcp_yaw=-math.pi / 4,
        base_position=[0.2, 0.0, 0.55],
        home_on_connect=True,
        hand_port=device.port,
    )
    robot = ModemFrankaDManus(config)
    assert list(robot.action_features) == list(SPEC.names) and len(SPEC.names) == 15
    robot.connect(calibrate=False)
    # libfranka (as root) made this thread SCHED_FIFO 99; the Dynamixel SDK busy-waits on it for
    # replies, which a real U2D2 gives in hardware but the fake only once it gets a CPU. Back to
    # normal scheduling for the test (the simulator needs no real-time client).
    os.sched_setscheduler(0, os.SCHED_OTHER, os.sched_param(0))
    try:
        obs = robot.get_observation()
        assert list(obs) == list(robot.proprioception_names) and len(obs) == 41  # the sim's in-hand layout
        home, _ = tcp(obs)
        low, high = np.asarray(SPEC.position_low), np.asarray(SPEC.position_high)
        xyz = 2.0 * (home - low) / (high - low) - 1.0
        hand = {j: (1.0 if j == "tf_mcp" else 0.0) for j in SPEC.hand_joint_names}  # thumb MCP to its top
        action = {
            "x": xyz[0],
            "y": xyz[1],
            "z": xyz[2],
            "yaw_cos": math.cos(0.8),
            "yaw_sin": math.sin(0.8),
            **hand,
        }
        for _ in range(3):
            sent = robot.send_action(action)
            time.sleep(PERIOD)
        obs = robot.get_observation()
        top = SPEC.hand_joint_high[SPEC.hand_joint_names.index("tf_mcp")]
        assert obs["tf_mcp.pos"] == pytest.approx(top, abs=2 * math.pi / 4096)
        assert sent["tf_mcp"] == pytest.approx(1.0, abs=1e-2)
        faults = robot.arm.safety.faults
        assert len(faults) <= JITTER_FAULTS and all(f.recovered for f in faults)
        # what the scripted moves of lerobot_modem.robots.procedures use (e.g. the upright test)
        assert robot.last_command is robot.arm.last_command and robot.last_command.hand.shape == (10,)
        assert isinstance(robot.wait_until_still(2.0), bool)
    finally:
        robot.disconnect()
        device.close()
    assert not robot.is_connected
    assert not device.refused_goals  # every hand target was inside the motors' limits
