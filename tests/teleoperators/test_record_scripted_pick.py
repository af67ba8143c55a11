"""`lerobot-record` with our Franka against franka-sim and the scripted bin-pick expert as the
teleoperator, then reward labelling: a loadable LeRobotDataset with `next.reward` (acceptance 2)."""

from __future__ import annotations

import math
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from lerobot.datasets.lerobot_dataset import LeRobotDataset

from lerobot_modem.rewards.labelling import LabelConfig, label_dataset
from lerobot_modem.robots import PROPRIOCEPTION_NAMES

LEROBOT_RECORD = Path(sys.executable).with_name("lerobot-record")
FPS, EPISODE_S, RESET_S = 12, 9, 1
TABLE_Z = 0.824


def record_pick_demos(franka_sim_host: str, tmp_path: Path, root: Path) -> None:
    """`lerobot-record` of two scripted bin-pick episodes into `root`."""
    args = [
        str(LEROBOT_RECORD),
        # until lerobot_modem/__init__ imports them, the plugin folders are named explicitly
        "--robot.discover_packages_path=lerobot_modem.robots",
        "--teleop.discover_packages_path=lerobot_modem.teleoperators",
        "--robot.type=modem_franka",
        f"--robot.robot_ip={franka_sim_host}",
        "--robot.realtime=ignore",
        "--robot.task=bin_pick",
        "--robot.ee_to_tcp_translation=[0.0, 0.0, 0.2104]",
        f"--robot.ee_to_tcp_yaw={-math.pi / 4}",
        "--robot.base_position=[0.2, 0.0, 0.55]",
        "--robot.home_on_connect=true",
        "--robot.id=sim",
        f"--robot.calibration_dir={tmp_path / 'calibration'}",
        "--teleop.type=modem_scripted_expert",
        "--teleop.task=bin_pick",
        "--teleop.object_position=[0.5, 0.0, 0.856]",
        f"--teleop.episode_steps={EPISODE_S * FPS}",
        f"--teleop.reset_steps={RESET_S * FPS}",
        "--dataset.repo_id=local/modem_pick_demos",
        f"--dataset.root={root}",
        f"--dataset.fps={FPS}",
        "--dataset.num_episodes=2",
        f"--dataset.episode_time_s={EPISODE_S}",
        f"--dataset.reset_time_s={RESET_S}",
        "--dataset.video=false",
        "--dataset.push_to_hub=false",
        "--dataset.single_task=Pick the block out of the bin and lift it.",
        "--play_sounds=false",
    ]
    env = {**os.environ, "HF_HUB_OFFLINE": "1", "HF_LEROBOT_HOME": str(tmp_path / "hf_lerobot")}
    done = subprocess.run(
        args, env=env, capture_output=True, text=True, timeout=240, stdin=subprocess.DEVNULL
    )
    assert done.returncode == 0, done.stdout[-3000:] + done.stderr[-5000:]


def episode_lengths(root: Path) -> list[int]:
    table = LeRobotDataset("local/modem_pick_demos", root=root).hf_dataset.with_format("numpy")
    return np.bincount(np.asarray(table["episode_index"])).tolist()


@pytest.mark.slow
def test_lerobot_record_scripted_pick_writes_a_rewarded_dataset(franka_sim_host, tmp_path):
    root = tmp_path / "pick_demos"
    record_pick_demos(franka_sim_host, tmp_path, root)
    # lerobot-record ends an episode after episode_time_s of wall clock while the expert counts
    # actions, so a host that stalls the loop (seen once in a CI run: 18 of 108 frames in the
    # first episode, the expert still above the bin) records a truncated episode; that is the
    # host's rate, not the recording's content, so it is recorded once more, and must be full then
    expected = EPISODE_S * FPS
    if min(episode_lengths(root)) < 0.9 * expected:
        (again := tmp_path / "again").mkdir()
        root = again / "pick_demos"
        record_pick_demos(franka_sim_host, again, root)
    assert min(episode_lengths(root)) >= 0.9 * expected, (episode_lengths(root), expected)

    recorded = LeRobotDataset("local/modem_pick_demos", root=root)
    assert recorded.meta.robot_type == "modem_franka" and recorded.num_episodes == 2
    assert recorded.meta.features["observation.state"]["names"] == list(PROPRIOCEPTION_NAMES)
    assert recorded.meta.features["action"]["names"] == ["x", "y", "z", "yaw_cos", "yaw_sin", "gripper"]

    labelled = label_dataset(
        LabelConfig(
            repo_id="local/modem_pick_demos",
            root=str(root),
            output_dir=str(tmp_path / "pick_demos_labelled"),
            task="bin_pick",
            success=[True, False],
            table_z=TABLE_Z,
        )
    )
    reloaded = LeRobotDataset("local/modem_pick_demos_labelled", root=tmp_path / "pick_demos_labelled")
    assert {"next.reward", "next.done"} <= set(reloaded.meta.features)
    assert reloaded.num_frames == recorded.num_frames == labelled.num_frames
    table = reloaded.hf_dataset.with_format("numpy")
    episode = np.asarray(table["episode_index"])
    reward = np.asarray(table["next.reward"]).reshape(-1)
    done_flags = np.asarray(table["next.done"]).reshape(-1)
    z = np.stack(table["observation.state"])[:, PROPRIOCEPTION_NAMES.index("tcp.z")]
    first, second = episode == 0, episode == 1
    # the expert went down into the bin (below 10 cm), closed, and lifted the block for good
    assert z[first].min() < TABLE_Z + 0.1 < z[first][-1]
    last_low = np.flatnonzero(z[first] < TABLE_Z + 0.1)[-1]
    assert np.all(reward[first][: last_low + 1] == 0) and np.all(reward[first][last_low + 1 :] == 1)
    assert reward[second].sum() == 0  # its verdict was "failed"
    assert done_flags[first][-1] and done_flags[second][-1] and done_flags.sum() == 2
    gripper = np.stack(table["action"])[:, -1]
    assert gripper[first].max() > 0 and gripper[first][0] < 0  # opened, then grasped
    sample = reloaded[int(np.flatnonzero(first)[-1])]
    assert float(sample["next.reward"]) == 1.0
