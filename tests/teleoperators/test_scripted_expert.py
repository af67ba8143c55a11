"""modem_scripted_expert without a simulator: robot lookup, the believed object, episode restarts."""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass

import draccus
import numpy as np
import pytest
from lerobot.teleoperators.config import TeleoperatorConfig

from lerobot_modem.envs.ik import hand_down_quat
from lerobot_modem.robots import live
from lerobot_modem.teleoperators import ModemScriptedExpert, ModemScriptedExpertConfig, RobotTaskView
from tests.cli import checkout_env, run_cli


def observation(position, yaw: float = math.pi / 4) -> dict[str, float]:
    w, x, y, z = hand_down_quat(yaw)
    return {
        "tcp.x": position[0],
        "tcp.y": position[1],
        "tcp.z": position[2],
        "tcp.qw": w,
        "tcp.qx": x,
        "tcp.qy": y,
        "tcp.qz": z,
    }


class RecordingRobot:
    """Stands in for a connected modem robot: its action keys and its latest observation."""

    id = "stand-in"
    name = "stand_in"
    action_features = dict.fromkeys(["x", "y", "z", "yaw_cos", "yaw_sin", "gripper"], float)

    def __init__(self) -> None:
        self.last_observation = observation([0.5, 0.0, 1.04])


@pytest.fixture
def robot():
    stand_in = RecordingRobot()
    live.register(stand_in)
    yield stand_in
    live.unregister(stand_in)


def test_view_reads_the_tcp_and_carries_a_grasped_object():
    view = RobotTaskView("bin_pick", [0.5, 0.0, 0.856], 0.0, [0.5, 0.0, 1.1])
    view.update(observation([0.5, 0.0, 0.98], yaw=1.0), gripper_closed=False)
    assert np.allclose(view.ee_position, [0.5, 0.0, 0.98]) and view.ee_yaw == pytest.approx(1.0)
    view.update(observation([0.5, 0.0, 0.98]), gripper_closed=True)  # closed too high: nothing held
    assert not view.holding
    view.update(observation([0.505, 0.0, 0.862]), gripper_closed=True)
    assert view.holding
    view.update(observation([0.505, 0.0, 1.1]), gripper_closed=True)
    assert view.object_position[2] == pytest.approx(0.856 + 1.1 - 0.862)
    view.update(observation([0.505, 0.0, 1.1]), gripper_closed=False)  # released: back in the bin
    assert not view.holding and view.object_position[2] == pytest.approx(0.856)


def test_expert_drives_the_robot_and_restarts_each_episode(robot):
    expert = ModemScriptedExpert(ModemScriptedExpertConfig(episode_steps=3, reset_steps=1))
    expert.connect()
    first = [expert.get_action() for _ in range(3)]
    reset = expert.get_action()
    again = expert.get_action()
    assert list(first[0]) == list(robot.action_features)
    assert first[0]["gripper"] < 0  # aligning over the block with the gripper open
    assert first[0]["z"] > -1.0 and reset["gripper"] < 0
    assert again == first[0]  # same seed, same start: a new episode begins
    expert.disconnect()


def test_lookup_errors_say_what_to_do():
    expert = ModemScriptedExpert(ModemScriptedExpertConfig())
    expert.connect()
    with pytest.raises(LookupError, match="exactly one connected modem robot.*connect the robot first"):
        expert.get_action()
    named = ModemScriptedExpert(ModemScriptedExpertConfig(robot_id="arm7"))
    named.connect()
    with pytest.raises(LookupError, match="no connected modem robot with id 'arm7'"):
        named.get_action()


def test_action_space_mismatch_is_refused(robot):
    robot.action_features = dict.fromkeys(["x", "y", "z"], float)
    expert = ModemScriptedExpert(ModemScriptedExpertConfig())
    expert.connect()
    with pytest.raises(ValueError, match="set --robot.task=bin_pick"):
        expert.get_action()


@pytest.mark.parametrize(
    ("overrides", "message"),
    [
        ({"task": "stacking"}, "task must be one of"),
        ({"object_position": [0.5, 0.0]}, "object_position must be 3"),
        ({"noise_std": 2.0}, "noise_std"),
        ({"episode_steps": 0}, "episode_steps must be >= 1"),
    ],
)
def test_bad_config_names_the_field(overrides, message):
    with pytest.raises(ValueError, match=message):
        ModemScriptedExpertConfig(**overrides)


def test_sim_only_tasks_are_refused_on_a_real_robot(robot):
    robot.action_features = dict.fromkeys(["x", "y", "z", "yaw_cos", "yaw_sin"], float)  # planar push
    expert = ModemScriptedExpert(ModemScriptedExpertConfig(task="planar_push"))
    expert.connect()
    with pytest.raises(ValueError, match="only the simulator has.*--robot.type=modem_sim"):
        expert.get_action()


@dataclass
class RecordLikeConfig:
    teleop: TeleoperatorConfig  # as lerobot-record's RecordConfig holds it


def test_a_refused_cli_value_is_logged_where_draccus_hides_it(caplog):
    with caplog.at_level(logging.ERROR, logger="lerobot_modem.config"), pytest.raises(Exception) as error:
        draccus.parse(
            RecordLikeConfig, args=["--teleop.type=modem_scripted_expert", "--teleop.task=stacking"]
        )
    assert "task must be one of" not in str(error.value)  # draccus: "Couldn't instantiate class ..."
    assert "invalid ModemScriptedExpertConfig: task must be one of" in caplog.text
    assert "got 'stacking'" in caplog.text


def test_lerobot_record_prints_why_a_teleop_config_is_refused(tmp_path):
    done = run_cli(
        "lerobot-record",
        "--robot.type=modem_sim",
        "--teleop.type=modem_scripted_expert",
        "--teleop.task=stacking",
        "--dataset.repo_id=local/refused",
        "--dataset.single_task=none",
        env=checkout_env(tmp_path),
        timeout=120,
    )
    assert done.returncode != 0
    assert "invalid ModemScriptedExpertConfig: task must be one of" in done.stderr, done.stderr[-3000:]
    assert "got 'stacking'" in done.stderr
