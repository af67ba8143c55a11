"""modem_franka against franka-sim with robots of their own: reflexes, recovery budget, workspace
clip, disconnect, realtime mode, cameras.

Each test connects its own robot; this module runs after test_franka_sim.py has released its
connection (franka-sim serves one client at a time).
"""

from __future__ import annotations

import math
import time

import franky
import numpy as np
import pytest

from lerobot_modem.control import action_space_for
from lerobot_modem.robots import ModemFranka, SafetyStopError
from tests.robots.conftest import sim_franka_config
from tests.robots.helpers import (
    JITTER_FAULTS,
    PERIOD,
    assert_back_filled,
    normalised,
    run_at_12hz,
    run_without_jitter_faults,
    tcp,
)


def test_provoked_reflex_is_counted_and_recovered(franka_sim_host, tmp_path):
    """Fast dynamics make franka-sim's strict limits trip a reflex, as a real Franka would."""
    robot = ModemFranka(
        sim_franka_config(
            franka_sim_host,
            tmp_path,
            max_consecutive_recoveries=50,
        )
    )
    robot.connect()  # homes at the default, gentle dynamics
    try:
        robot.set_dynamics(0.8)
        home, _ = tcp(robot.get_observation())
        far = normalised(home + [0.06, -0.06, -0.06], math.pi / 4)
        for _ in range(15):
            robot.get_observation()
            robot.send_action(far)
            time.sleep(PERIOD)
            if robot.safety_violations:
                break
        assert robot.safety_violations >= 1
        fault = robot.safety.faults[0]
        assert fault.kind == "reflex" and fault.recovered and "reflex" in fault.detail
        assert robot.safety.recoveries == robot.safety_violations
        # recovered: at gentle dynamics the same robot tracks again without new faults
        robot.set_dynamics(0.1)
        robot.wait_until_still()  # a reflex of the last fast motion is recovered (and counted) here
        assert not robot.in_reflex
        before = robot.safety_violations
        here, _ = tcp(robot.get_observation())
        # a jitter reflex that aborts this stream leaves the arm short: stream again (as elsewhere)
        run_without_jitter_faults(robot, [normalised(here + [0.0, 0.0, -0.03], math.pi / 4)] * 15)
        later = robot.safety.faults[before:]  # at most a rare timing-jitter reflex (test_franka_sim.py)
        assert len(later) <= JITTER_FAULTS and all(f.recovered for f in later)
        assert tcp(robot.get_observation())[0][2] < here[2] - 0.01
    finally:
        robot.disconnect()


def test_recovery_budget_exhausted_raises(franka_sim_host, tmp_path):
    robot = ModemFranka(
        sim_franka_config(
            franka_sim_host,
            tmp_path,
            max_consecutive_recoveries=0,
        )
    )
    robot.connect()
    try:
        robot.set_dynamics(0.8)
        home, _ = tcp(robot.get_observation())
        with pytest.raises(SafetyStopError, match="needs a person"):
            for _ in range(30):
                robot.get_observation()
                robot.send_action(normalised(home + [0.06, 0.06, -0.06], math.pi / 4))
                time.sleep(PERIOD)
        assert robot.safety_violations == 1 and not robot.safety.faults[0].recovered
    finally:
        robot.disconnect()
        probe = franky.Robot(franka_sim_host, realtime_config=franky.RealtimeConfig.Ignore)
        probe.recover_from_errors()


def test_disconnect_stops_motion(franka_sim_host, tmp_path):
    robot = ModemFranka(sim_franka_config(franka_sim_host, tmp_path))
    robot.connect()
    target = np.array([0.65, 0.2, 1.2])
    for _ in range(5):
        robot.send_action(normalised(target, 0.8))
        time.sleep(PERIOD)
    robot.disconnect()  # mid-motion
    assert not robot.is_connected
    probe = franky.Robot(franka_sim_host, realtime_config=franky.RealtimeConfig.Ignore)
    time.sleep(0.3)
    first = np.array(probe.state.q)
    time.sleep(0.5)
    assert np.abs(np.array(probe.state.q) - first).max() < 1e-3  # at rest
    stopped_at = robot.frames.tcp_world(probe.state.O_T_EE.matrix)[:3, 3]
    assert np.linalg.norm(stopped_at - target) > 0.05  # stopped on the way, not at the target


def test_missing_camera_fails_with_what_to_check(franka_sim_host, tmp_path):
    from lerobot.cameras.opencv import OpenCVCameraConfig

    camera = OpenCVCameraConfig(index_or_path="/dev/modem-no-such-camera", fps=30, width=64, height=48)
    robot = ModemFranka(
        sim_franka_config(franka_sim_host, tmp_path, home_on_connect=False, cameras={"top": camera})
    )
    with pytest.raises(ConnectionError, match=r"camera 'top' \(type opencv.*lerobot-find-cameras"):
        robot.connect()
    assert not robot.is_connected


def test_strict_realtime_without_rt_kernel_explains(franka_sim_host, tmp_path):
    robot = ModemFranka(sim_franka_config(franka_sim_host, tmp_path, realtime="enforce"))
    with pytest.raises(RuntimeError, match="real-time kernel.*PREEMPT_RT.*realtime=ignore"):
        robot.connect()
    assert not robot.is_connected


def test_workspace_clip(franka_sim_host, tmp_path):
    """Planar push's box tops out at z = 0.965; the home TCP (z = 1.037 here) is above it. A target
    far above the box is clipped to its top face, so the arm goes down to the face, not up."""
    spec = action_space_for("planar_push")
    robot = ModemFranka(sim_franka_config(franka_sim_host, tmp_path, task="planar_push"))
    robot.connect()
    try:
        home, _ = tcp(robot.get_observation())
        assert home[2] > spec.position_high[2] + 0.05
        low, high = np.asarray(spec.position_low), np.asarray(spec.position_high)
        xy = 2.0 * (home[:2] - low[:2]) / (high[:2] - low[:2]) - 1.0
        outside = {
            "x": xy[0],
            "y": xy[1],
            "z": 25.0,
            "yaw_cos": math.cos(math.pi / 4),
            "yaw_sin": math.sin(math.pi / 4),
        }
        for _ in range(40):
            robot.get_observation()
            sent = robot.send_action(outside)
            assert sent["z"] <= 1.0
            assert np.all(robot.last_command.position >= low - 1e-9)
            assert np.all(robot.last_command.position <= high + 1e-9)
            time.sleep(PERIOD)
        robot.wait_until_still()
        position, _ = tcp(robot.get_observation())
        assert position[2] == pytest.approx(high[2], abs=3e-3)
        faults = robot.safety.faults
        assert len(faults) <= JITTER_FAULTS and all(f.recovered for f in faults)
    finally:
        robot.disconnect()


def test_camera_frames_and_a_stalled_camera_stops_the_robot(franka_sim_host, tmp_path):
    from lerobot_modem.control.depth import depth_to_uint8
    from lerobot_modem.robots.cameras import CameraStalledError
    from tests.robots.config_fake_camera import FakeCameraConfig

    camera = FakeCameraConfig(width=32, height=24, fps=30, use_depth=True, depth_mm=1200)
    robot = ModemFranka(
        sim_franka_config(franka_sim_host, tmp_path, cameras={"top": camera}, camera_timeout_ms=200)
    )
    assert robot.observation_features["top"] == (24, 32, 3)
    assert robot.observation_features["top_depth"] == (24, 32, 1)
    robot.connect()
    try:
        obs = robot.get_observation()
        assert obs["top"].shape == (24, 32, 3)
        assert obs["top_depth"].dtype == np.uint8 and np.all(
            obs["top_depth"] == depth_to_uint8(np.float32(1.2))
        )
        home, _ = tcp(obs)
        far_below = normalised(home + [0.0, 0.0, -0.15], math.pi / 4)
        for _ in range(3):  # the control loop is streaming targets: the arm is moving
            robot.get_observation()
            robot.send_action(far_below)
            time.sleep(PERIOD)
        robot.cameras["top"].stall()
        with pytest.raises(CameraStalledError, match=r"camera 'top' .*no frame within 200 ms"):
            for _ in range(10):  # one of these sees a frame older than 200 ms
                robot.get_observation()
                robot.send_action(far_below)
                time.sleep(PERIOD)
        *before, stall = robot.safety.faults
        assert stall.kind == "camera" and robot.safety_violations == len(before) + 1
        assert len(before) <= JITTER_FAULTS and all(f.kind == "reflex" and f.recovered for f in before)
        time.sleep(0.3)
        first = robot.proprioception()
        time.sleep(0.5)
        later = robot.proprioception()
        assert max(abs(later[f"joint{i}.pos"] - first[f"joint{i}.pos"]) for i in range(1, 8)) < 1e-3
        stopped, _ = tcp(later)
        assert np.linalg.norm(stopped - robot.last_command.position) > 0.005  # halted short of it
    finally:
        robot.disconnect()


def test_robot_as_env_paces_steps_and_reports_deadlines(franka_sim_host, tmp_path):
    from lerobot_modem.robots import PROPRIOCEPTION_NAMES
    from lerobot_modem.robots.gym_env import CONTROL_PERIOD_S, RobotTaskEnv

    robot = ModemFranka(sim_franka_config(franka_sim_host, tmp_path))
    robot.connect()
    env = RobotTaskEnv(robot, episode_length=20, task_description="pick")
    try:
        obs, info = env.reset(seed=0)
        assert obs["agent_pos"].shape == (23,) and env.observation_space.contains(obs)
        assert info["safety_episode_violations"] == 0 and not info["is_success"]
        tcp_index = PROPRIOCEPTION_NAMES.index("tcp.x")
        home = obs["agent_pos"][tcp_index : tcp_index + 3].astype(np.float64)
        rng = np.random.default_rng(0)
        start = time.perf_counter()
        infos, truncated = [], False
        while not truncated:  # small random targets around home, as seeding explores
            target = home + rng.normal(0.0, 0.01, 3)
            action = np.array(list(normalised(target, math.pi / 4).values()), dtype=np.float32)
            obs, reward, terminated, truncated, info = env.step(action)
            infos.append(info)
        elapsed = time.perf_counter() - start
        assert len(infos) == 20 and not terminated and reward == 0.0
        # 12.5 Hz pacing: an episode cannot run faster than its schedule; late steps are reported
        assert elapsed >= 19 * CONTROL_PERIOD_S
        assert infos[-1]["episode_deadline_misses"] == sum(i["deadline_missed"] for i in infos)
        assert all(i["step_duration_s"] > 0 for i in infos)
        flagged = sum(i["safety_violation"] for i in infos)
        assert infos[-1]["safety_episode_violations"] >= flagged
        assert flagged <= JITTER_FAULTS
        with pytest.raises(ValueError, match="action must have shape \\(6,\\)"):
            env.step(np.zeros(5))
    finally:
        env.close()
    assert not robot.is_connected


@pytest.mark.parametrize("held", [True, False])
def test_bin_pick_drop_check(franka_sim_host, tmp_path, held):
    """The post-episode check: image the bin with the arm away, release over the drop point, image
    again. The test camera shows a block in the drop window once it has been released there."""
    from lerobot_modem.rewards import window_mask
    from lerobot_modem.robots.procedures import bin_pick_drop_check
    from tests.robots.config_fake_camera import FakeCameraConfig

    drop, away = np.array([0.575, 0.0, 1.1]), np.array([0.45, 0.15, 1.1])
    robot = ModemFranka(
        sim_franka_config(
            franka_sim_host, tmp_path, cameras={"top": FakeCameraConfig(width=32, height=24, fps=30)}
        )
    )
    robot.connect()
    landed = {"block": False, "released_at": None}

    def top_view() -> np.ndarray:
        frame = np.full((24, 32, 3), 60, dtype=np.uint8)  # the empty bin
        command = robot.last_command
        if held and command is not None and command.gripper == 0.0 and landed["released_at"] is None:
            landed["released_at"] = command.position.copy()
            landed["block"] = bool(np.linalg.norm(command.position - drop) < 0.01)
        if landed["block"]:
            frame[8:16, 12:20] = 230  # the block, in the drop window
        return frame

    robot.cameras["top"].frame_fn = top_view
    try:
        here, _ = tcp(robot.get_observation())
        run_at_12hz(robot, [normalised(here, math.pi / 4, gripper=1.0)] * 5)  # the episode ended holding
        success = bin_pick_drop_check(robot, "top", window_mask((24, 32), 12, 16, 6), drop, away)
        assert success is held
        if held:
            assert np.linalg.norm(landed["released_at"] - drop) < 0.01  # opened over the drop point only
        final, _ = tcp(robot.get_observation())
        assert np.linalg.norm(final - away) < 0.01
        faults = robot.safety.faults
        assert len(faults) <= JITTER_FAULTS and all(f.recovered for f in faults)
    finally:
        robot.disconnect()


TABLE_Z = 0.824


def checked_episode(connected, robot_cfg, tmp_path, at_home: int, gripper: float, **reward):
    """One 16-step RobotTaskEnv episode with the post-episode check of `reward` on the robot that
    `connected()` builds and connects (the home height counts as "down": low_height is 2 cm above
    it): `at_home` steps at home, then lift 8 cm. Returns the robot (disconnected after the check)
    and the episode: the step infos, the last step's reward, the TCP height above the table at each
    step (what the back-fill reads) and the TCP position after the check.

    A jitter reflex (tests/robots/helpers.py) that aborts the lift leaves the arm low for the rest
    of the 1.3 s episode while it recovers: the episode then runs again on a fresh connection, at
    most JITTER_FAULTS times; any other fault, or a lift missed without one, is returned as is."""
    for attempt in range(JITTER_FAULTS + 1):
        robot = connected()
        episode = one_checked_episode(robot, robot_cfg, tmp_path, at_home, gripper, **reward)
        heights, low = episode[2]
        faults = robot.safety.faults
        jittered = bool(faults) and all(f.kind == "reflex" and f.recovered for f in faults)
        if heights[-1] >= low or not jittered or attempt == JITTER_FAULTS:
            return robot, episode


def one_checked_episode(robot, robot_cfg, tmp_path, at_home: int, gripper: float, **reward):
    """One try of checked_episode on a connected robot; disconnects it (the env's close)."""
    from lerobot_modem.online.config import OnlineConfig, RobotRewardConfig
    from lerobot_modem.online.sources import robot_episode_check
    from lerobot_modem.robots.gym_env import RobotTaskEnv

    home, _ = tcp(robot.get_observation())
    reward_cfg = RobotRewardConfig(table_z=TABLE_Z, low_height=float(home[2] - TABLE_Z) + 0.02, **reward)
    check = robot_episode_check(OnlineConfig(robot=robot_cfg, reward=reward_cfg, output_dir=tmp_path), robot)
    env = RobotTaskEnv(robot, episode_length=16, episode_check=check)
    z = [k for k, v in robot.observation_features.items() if v is float].index("tcp.z")  # agent_pos order
    try:
        env.reset(seed=0)
        infos, heights = [], []
        for t in range(16):  # the EMA takes a few steps to clear the 2 cm
            target = home + np.array([0.0, 0.0, 0.0 if t < at_home else 0.08])
            obs, last, _, truncated, info = env.step(
                np.array(list(normalised(target, math.pi / 4, gripper).values()))
            )
            infos.append(info)
            heights.append(float(obs["agent_pos"][z]) - TABLE_Z)
        assert truncated
        return infos, last, (np.array(heights), reward_cfg.low_height), tcp(robot.get_observation())[0]
    finally:
        env.close()


@pytest.mark.parametrize("held", [True, False])
def test_drop_check_back_fills_the_episode_rewards(franka_sim_host, tmp_path, held):
    """reward.source=drop_check on the robot env: after the last step the drop test runs and the
    episode's rewards are back-filled from the TCP heights (1 after the last low step if held)."""
    from tests.robots.config_fake_camera import FakeCameraConfig

    drop, away = [0.575, 0.0, 1.1], [0.45, 0.15, 1.1]
    robot_cfg = sim_franka_config(
        franka_sim_host, tmp_path, cameras={"top": FakeCameraConfig(width=32, height=24, fps=30)}
    )

    def connected() -> ModemFranka:
        robot = ModemFranka(robot_cfg)
        robot.connect()
        released = {"over_drop": False}

        def top_view() -> np.ndarray:
            frame = np.full((24, 32, 3), 60, dtype=np.uint8)
            command = robot.last_command
            if held and command is not None and command.gripper == 0.0:
                released["over_drop"] |= bool(np.linalg.norm(command.position - np.asarray(drop)) < 0.01)
            if released["over_drop"]:
                frame[8:16, 12:20] = 230  # the released block in the drop window
            return frame

        robot.cameras["top"].frame_fn = top_view
        return robot

    robot, (infos, reward, heights, _) = checked_episode(
        connected, robot_cfg, tmp_path, at_home=4, gripper=1.0,  # closed: the episode ends holding
        source="drop_check", camera="top", window=[12, 16, 6], drop_position=drop, away_position=away,
    )  # fmt: skip
    assert_back_filled(infos, reward, held, heights, still_low=4)
    assert not robot.is_connected


class FrankaWithOpenHand(ModemFranka):
    """modem_franka that also reports the three MCP joints, open: stands in for the D'Manus in the
    upright test (the fake Dynamixel bus answers too late on a loaded 2-core box)."""

    @property
    def observation_features(self) -> dict:
        from lerobot_modem.rewards.labelling import MCP_NAMES

        return {**super().observation_features, **dict.fromkeys(MCP_NAMES, float)}

    def get_observation(self) -> dict:
        from lerobot_modem.rewards.labelling import MCP_NAMES

        return {**super().get_observation(), **dict.fromkeys(MCP_NAMES, 0.0)}


@pytest.mark.parametrize("upright", [True, False])
def test_upright_check_back_fills_the_in_hand_rewards(franka_sim_host, tmp_path, upright):
    """reward.source=upright_check on the robot env: after the last step the hand opens and moves
    away, the top camera's depth over the bin decides, and the rewards are back-filled (1 after
    the last low step where the MCPs are open, if the bottle stands)."""
    from tests.robots.config_fake_camera import FakeCameraConfig

    # a standing bottle is 0.6 m from the top camera, one lying down as far as the bin floor (1 m)
    top = FakeCameraConfig(width=32, height=24, fps=30, use_depth=True, depth_mm=600 if upright else 1000)
    robot_cfg = sim_franka_config(franka_sim_host, tmp_path, cameras={"top": top})

    def connected() -> ModemFranka:
        robot = FrankaWithOpenHand(robot_cfg)
        robot.connect()
        return robot

    probe = connected()
    home, _ = tcp(probe.get_observation())
    probe.disconnect()
    away = (home + [0.0, 0.1, 0.08]).tolist()
    robot, (infos, reward, heights, final) = checked_episode(
        connected, robot_cfg, tmp_path, at_home=4, gripper=-1.0,
        source="upright_check", camera="top", mask=[4, 20, 4, 28], away_position=away,
        upright_max_depth=0.8, upright_min_pixels=100,
    )  # fmt: skip
    assert_back_filled(infos, reward, upright, heights, still_low=4)
    assert np.linalg.norm(final - np.asarray(away)) < 0.01  # moved away to look
    assert not robot.is_connected
