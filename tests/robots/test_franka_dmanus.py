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
from tests.robots.helpers import JITTER_FAULTS, PERIOD, assert_back_filled, tcp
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
    finally:
        robot.disconnect()
        device.close()
    assert not robot.is_connected
    assert not device.refused_goals  # every hand target was inside the motors' limits


@pytest.mark.filterwarnings("ignore:This process .* is multi-threaded:DeprecationWarning")
@pytest.mark.parametrize("upright", [True, False])
def test_upright_check_back_fills_the_in_hand_rewards(franka_sim_host, tmp_path, upright):
    """reward.source=upright_check on the arm + hand: after the last step the hand opens and moves
    away, the top camera's depth over the bin decides, and the rewards are back-filled (1 after the
    last low step where the MCPs are open, if the bottle stands)."""
    from lerobot_modem.online.config import OnlineConfig, RobotRewardConfig
    from lerobot_modem.online.sources import robot_episode_check
    from lerobot_modem.robots.gym_env import RobotTaskEnv
    from tests.robots.config_fake_camera import FakeCameraConfig

    device = FakeDynamixelProcess(dict.fromkeys(DMANUS_MOTOR_IDS.values(), XM430_W350))
    write_calibration_file(tmp_path, "rig", wide_calibration())
    # a standing bottle is 0.6 m from the top camera, one lying down as far as the bin floor (1 m)
    top = FakeCameraConfig(width=32, height=24, fps=30, use_depth=True, depth_mm=600 if upright else 1000)
    config = ModemFrankaDManusConfig(
        id="rig", calibration_dir=tmp_path, robot_ip=franka_sim_host, realtime="ignore",
        ee_to_tcp_translation=[0.0, 0.0, 0.2104], ee_to_tcp_yaw=-math.pi / 4, base_position=[0.2, 0.0, 0.55],
        home_on_connect=True, hand_port=device.port, cameras={"top": top},
    )  # fmt: skip
    robot = ModemFrankaDManus(config)
    robot.connect(calibrate=False)
    os.sched_setscheduler(0, os.SCHED_OTHER, os.sched_param(0))  # see test_arm_and_hand_as_one_robot
    try:
        home, _ = tcp(robot.get_observation())
        table_z = 0.824
        reward_cfg = RobotRewardConfig(
            source="upright_check", camera="top", mask=[4, 20, 4, 28], away_position=(home + [0.0, 0.1, 0.08]).tolist(),
            upright_max_depth=0.8, upright_min_pixels=100, table_z=table_z,
            low_height=float(home[2] - table_z) + 0.02,  # home counts as "down in the bin"
        )  # fmt: skip
        cfg = OnlineConfig(robot=config, reward=reward_cfg, output_dir=tmp_path / "run")
        env = RobotTaskEnv(robot, episode_length=12, episode_check=robot_episode_check(cfg, robot))
        low, high = np.asarray(SPEC.position_low), np.asarray(SPEC.position_high)
        hand_low, hand_high = np.asarray(SPEC.hand_joint_low), np.asarray(SPEC.hand_joint_high)
        open_hand = 2.0 * (0.0 - hand_low) / (hand_high - hand_low) - 1.0  # every joint at 0 rad
        env.reset(seed=0)
        infos = []
        for t in range(12):  # 4 steps at home, then lift 8 cm with the hand open
            target = home + np.array([0.0, 0.0, 0.0 if t < 4 else 0.08])
            xyz = 2.0 * (target - low) / (high - low) - 1.0
            action = np.concatenate([xyz, [math.cos(0.8), math.sin(0.8)], open_hand])
            _, reward, _, truncated, info = env.step(action)
            infos.append(info)
        assert truncated
        assert_back_filled(infos, reward, upright, still_low=4, min_rewarded=4)
        final, _ = tcp(robot.get_observation())
        assert np.linalg.norm(final - np.asarray(reward_cfg.away_position)) < 0.01  # moved away to look
    finally:
        robot.disconnect()
        device.close()
