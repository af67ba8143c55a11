"""`lerobot-record` / `lerobot-replay` on `--robot.type=modem_sim` (issue 12 section 5): the sim-backed
robot has what LeRobot's scripts read from a robot, its scenes restart at every recorded episode,
and the teleoperators that fit it (`modem_scripted_expert`, `modem_ee_delta`) drive it."""

from __future__ import annotations

import sys
from pathlib import Path

import draccus
import numpy as np
import pytest
from lerobot.datasets.lerobot_dataset import LeRobotDataset
from lerobot.scripts.lerobot_record import RecordConfig, record

from lerobot_modem.robots import PROPRIOCEPTION_NAMES, ModemSim, ModemSimConfig, live
from lerobot_modem.teleoperators import (
    ModemEEDelta,
    ModemEEDeltaConfig,
    ModemScriptedExpert,
    ModemScriptedExpertConfig,
)
from tests.cli import checkout_env, run_cli
from tests.teleoperators.config_fake_deltas import FakeDeltasConfig  # registers modem_test_deltas
from tests.teleoperators.fake_deltas import FakeDeltas

BIN = Path(sys.executable).parent
TCP_X, TCP_Z = PROPRIOCEPTION_NAMES.index("tcp.x"), PROPRIOCEPTION_NAMES.index("tcp.z")


def episode_length(episode: np.ndarray, steps: int) -> int:
    """The two recorded episodes hold `steps` frames each. LeRobot's recorder runs
    episode_time_s of wall time at fps, so a tick late on a loaded machine may drop the last
    frame (seen once with three experiments on two cores): allow that one, and return the
    length both episodes share."""
    counts = np.bincount(episode)
    assert len(counts) == 2 and all(steps - 1 <= c <= steps for c in counts), counts.tolist()
    return int(counts.min())


def table(root: Path, repo_id: str):
    dataset = LeRobotDataset(repo_id, root=root)
    frames = dataset.hf_dataset.with_format("numpy")
    return (
        dataset,
        np.asarray(frames["episode_index"]),
        np.stack(frames["observation.state"]),
        np.stack(frames["action"]),
    )


def test_modem_sim_has_what_lerobot_record_reads(tmp_path):
    robot = ModemSim(ModemSimConfig(task="bin_pick", image_size=32, episode_steps=3, reset_steps=1))
    assert set(robot.cameras) == {"left", "right"}  # the image writer is sized by len(cameras)
    assert robot.cameras["left"] == robot.observation_features["left"] == (32, 32, 3)
    assert not robot.is_connected and robot.last_observation is None
    robot.connect()
    try:
        assert live.live_robot() is robot  # the teleoperators find it
        scenes = []
        for _ in range(9):
            observation = robot.get_observation()
            assert robot.last_observation is observation
            scenes.append(robot.scene_resets)
            robot.send_action(dict.fromkeys(robot.action_features, 0.0))
        # a new scene every episode_steps + reset_steps observations, at an episode's first one
        assert scenes == [1, 1, 1, 1, 2, 2, 2, 2, 3]
    finally:
        robot.disconnect()
    with pytest.raises(LookupError):
        live.live_robot()


@pytest.mark.parametrize("task", ["planar_push", "bin_pick"])
def test_scripted_expert_solves_the_task_on_modem_sim(task, caplog):
    robot = ModemSim(ModemSimConfig(task=task, image_size=32))
    expert = ModemScriptedExpert(ModemScriptedExpertConfig(task=task))
    expert.connect()
    robot.connect()
    try:
        solved = False
        for _ in range(robot.env.episode_length):
            robot.get_observation()
            robot.send_action(expert.get_action())
            solved |= robot.task_reward()[1]
        assert solved
        assert "modem_sim has no --robot.episode_steps" in caplog.text  # one scene for every episode
    finally:
        robot.disconnect()
        expert.disconnect()


def test_sim_expert_needs_the_robot_on_its_task():
    robot = ModemSim(ModemSimConfig(task="incline_push", image_size=32))  # same action keys
    expert = ModemScriptedExpert(ModemScriptedExpertConfig(task="planar_push"))
    expert.connect()
    robot.connect()
    try:
        robot.get_observation()
        with pytest.raises(ValueError, match="set --robot.task=planar_push"):
            expert.get_action()
    finally:
        robot.disconnect()


def test_ee_deltas_need_the_robot_s_action_space():
    robot = ModemSim(ModemSimConfig(task="planar_push", image_size=32))  # 5-D: no gripper
    teleop = ModemEEDelta(
        ModemEEDeltaConfig(source_type="modem_test_deltas"), source=FakeDeltas(FakeDeltasConfig())
    )
    teleop.connect()
    robot.connect()
    try:
        robot.get_observation()
        with pytest.raises(ValueError, match="set --teleop.task to the robot's task"):
            teleop.get_action()
    finally:
        robot.disconnect()
        teleop.disconnect()


def record_config(tmp_path, *args: str) -> RecordConfig:
    return draccus.parse(
        RecordConfig,
        args=[
            "--robot.type=modem_sim",
            "--robot.image_size=32",
            f"--dataset.root={tmp_path / 'demos'}",
            "--dataset.repo_id=local/modem_sim_demos",
            "--dataset.no_stamp=true",
            "--dataset.video=false",
            "--dataset.push_to_hub=false",
            "--dataset.single_task=test",
            "--play_sounds=false",
            *args,
        ],
    )


def test_lerobot_record_with_ee_deltas_on_modem_sim(tmp_path):
    """modem_ee_delta with a fake input device: the target starts at the home TCP of every scene."""
    fps, steps = 10, 6
    cfg = record_config(
        tmp_path,
        "--robot.task=bin_pick",
        f"--robot.episode_steps={steps}",
        "--teleop.type=modem_ee_delta",
        "--teleop.source_type=modem_test_deltas",
        "--teleop.task=bin_pick",
        "--teleop.step_m=0.02",
        f"--dataset.fps={fps}",
        "--dataset.num_episodes=2",
        f"--dataset.episode_time_s={steps / fps}",
        "--dataset.reset_time_s=0",
    )
    cfg.teleop.source_config = lambda: FakeDeltasConfig(script=[[1.0, 0.0, 0.0, 1.0]])  # +x forever
    record(cfg)
    dataset, episode, state, action = table(tmp_path / "demos", "local/modem_sim_demos")
    assert dataset.meta.robot_type == "modem_sim" and dataset.num_episodes == 2
    assert dataset.meta.features["observation.images.left"]["shape"] == (32, 32, 3)
    n = episode_length(episode, steps)
    first, second = episode == 0, episode == 1
    assert np.allclose(state[first][0], state[second][0], atol=1e-4)  # the arm at home again
    # the normalised x target grows by the same step in both episodes: re-anchored at home
    assert np.allclose(action[first][:n, 0], action[second][:n, 0], atol=1e-4)
    assert np.all(np.diff(action[first][:, 0]) > 0)
    assert state[first][-1, TCP_X] > state[first][0, TCP_X] + 0.02  # the arm followed


@pytest.mark.slow
def test_lerobot_record_and_replay_scripted_demos_on_modem_sim(tmp_path):
    """The command a user without a Franka tries first, then lerobot-replay of its episodes."""
    fps, steps, reset = 10, 55, 2
    root = tmp_path / "pick_demos"
    env = checkout_env(tmp_path)
    done = run_cli(
        "lerobot-record",
        "--robot.type=modem_sim",
        "--robot.task=bin_pick",
        "--robot.image_size=32",
        f"--robot.episode_steps={steps}",
        f"--robot.reset_steps={reset}",
        "--teleop.type=modem_scripted_expert",
        "--teleop.task=bin_pick",
        "--dataset.repo_id=local/modem_sim_pick",
        f"--dataset.root={root}",
        "--dataset.no_stamp=true",
        f"--dataset.fps={fps}",
        "--dataset.num_episodes=2",
        f"--dataset.episode_time_s={steps / fps}",
        f"--dataset.reset_time_s={reset / fps}",
        "--dataset.video=false",
        "--dataset.push_to_hub=false",
        "--dataset.single_task=Pick the block out of the bin and lift it.",
        "--play_sounds=false",
        env=env,
        timeout=300,
    )
    assert done.returncode == 0, done.stdout[-3000:] + done.stderr[-5000:]
    dataset, episode, state, action = table(root, "local/modem_sim_pick")
    assert dataset.meta.robot_type == "modem_sim"
    episode_length(episode, steps)
    assert dataset.meta.features["observation.state"]["names"] == list(PROPRIOCEPTION_NAMES)
    assert dataset.meta.features["action"]["names"] == ["x", "y", "z", "yaw_cos", "yaw_sin", "gripper"]

    # each episode is the expert's pick in a fresh scene (seed, seed + 1): replaying its actions on
    # that scene reproduces the recorded states and lifts the block
    for index in (0, 1):
        robot = ModemSim(ModemSimConfig(task="bin_pick", image_size=32, seed=index))
        robot.connect()
        try:
            for recorded_state, recorded_action in zip(
                state[episode == index], action[episode == index], strict=True
            ):
                replayed = robot.get_observation()
                assert np.allclose([replayed[k] for k in PROPRIOCEPTION_NAMES], recorded_state, atol=1e-4)
                robot.send_action(dict(zip(robot.action_features, recorded_action.tolist(), strict=True)))
            assert robot.task_reward() == (1.0, True)
        finally:
            robot.disconnect()
        assert action[episode == index][:, -1].max() > 0  # it closed the gripper

    replay = run_cli(
        "lerobot-replay",
        "--robot.type=modem_sim",
        "--robot.task=bin_pick",
        "--robot.image_size=32",
        "--robot.seed=1",
        "--dataset.repo_id=local/modem_sim_pick",
        f"--dataset.root={root}",
        "--dataset.episode=1",
        f"--dataset.fps={fps}",
        "--play_sounds=false",
        env=env,
        timeout=120,
    )
    assert replay.returncode == 0, replay.stdout[-3000:] + replay.stderr[-5000:]
