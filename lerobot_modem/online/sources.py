"""Where a run's episodes come from: a simulated task (`--env.type`) or a LeRobot robot (`--robot.type`).

Both give the engine gymnasium envs with the same observation and info keys (`agent_pos`,
`pixels`, `is_success`, `safety_violation`, `safety_episode_violations`), so the training loop has
one code path. A robot is wrapped in `RobotTaskEnv`: every step paced to the control period,
late steps reported, every robot fault counted as a safety violation. The robot is created first
and connected only by `start()`, after the engine has checked the policy, the demos and the
features against it, so a bad configuration fails before anything moves.
"""

from __future__ import annotations

import logging
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import gymnasium as gym
import numpy as np
from lerobot.configs import PolicyFeature
from lerobot.envs.utils import env_to_policy_features
from lerobot.robots.robot import Robot
from lerobot.utils.feature_utils import dataset_to_policy_features, hw_to_dataset_features

from lerobot_modem.online.config import POST_EPISODE_CHECK_TASKS, OnlineConfig
from lerobot_modem.rewards import (
    ImageDifferenceDetector,
    LuvColourDetector,
    UprightDepthDetector,
    backfill_in_hand_rewards,
    backfill_pick_rewards,
    heights_above_table,
    mcp_joints_open,
    rectangle_mask,
    window_mask,
)
from lerobot_modem.rewards.labelling import MCP_NAMES
from lerobot_modem.robots.gym_env import EpisodeCheck, RobotTaskEnv
from lerobot_modem.tasks import task as task_spec

log = logging.getLogger(__name__)


@dataclass
class EpisodeSource:
    name: str
    """Env type, or `<robot type>_<task>`: default dataset / output names."""
    task: str
    """Task key (planar_push, ...)."""
    features: dict[str, PolicyFeature]
    fps: float
    episode_length: int
    robot_type: str
    """Written into the online dataset's metadata."""
    env: gym.Env | None = None
    eval_env: gym.Env | None = None
    robot: Robot | None = None
    reward_fn: Callable[[dict[str, Any]], tuple[float, bool]] | None = None
    episode_check: EpisodeCheck | None = None
    deadline_tolerance_s: float = 0.01

    @property
    def is_robot(self) -> bool:
        return self.robot is not None

    def start(self) -> None:
        """Connect the robot (the arm may move to home) and wrap it; a simulated task is ready."""
        if self.robot is None or self.env is not None:
            return
        self.robot.connect()
        description = f"{self.task.replace('_', ' ')} ({self.robot.name})"
        self.env = RobotTaskEnv(
            self.robot,
            self.episode_length,
            reward_fn=self.reward_fn,
            control_period_s=1.0 / self.fps,
            deadline_tolerance_s=self.deadline_tolerance_s,
            task_description=description,
            episode_check=self.episode_check,
        )
        self.eval_env = self.env  # one robot: evaluation episodes run on it between training episodes

    def close(self) -> None:
        """Stop: a robot is disconnected (which stops its motion) even if it never got wrapped."""
        for env in {id(e): e for e in (self.env, self.eval_env) if e is not None}.values():
            env.close()
        if self.robot is not None and self.robot.is_connected:
            self.robot.disconnect()


def open_source(cfg: OnlineConfig) -> EpisodeSource:
    if cfg.env is not None:
        return EpisodeSource(
            name=cfg.env.type,
            task=cfg.env.task.split("-")[0],
            features=env_to_policy_features(cfg.env),
            fps=cfg.env.fps,
            episode_length=cfg.env.episode_length,
            robot_type="franka_sim",
            env=gym.make(cfg.env.gym_id, **cfg.env.gym_kwargs),
            eval_env=gym.make(cfg.env.gym_id, **cfg.env.gym_kwargs),
        )
    from lerobot.robots.utils import make_robot_from_config

    robot = make_robot_from_config(cfg.robot)
    task = cfg.robot.task
    features = dataset_to_policy_features(
        {
            **hw_to_dataset_features(robot.observation_features, "observation"),
            **hw_to_dataset_features(robot.action_features, "action"),
        }
    )
    return EpisodeSource(
        name=f"{cfg.robot.type}_{task}",
        task=task,
        features=features,
        fps=cfg.control.fps,
        episode_length=cfg.control.episode_length or task_spec(task).episode_length,
        robot_type=cfg.robot.type,
        robot=robot,
        reward_fn=robot_reward(cfg, robot),
        episode_check=robot_episode_check(cfg, robot),
        deadline_tolerance_s=cfg.control.deadline_tolerance_s,
    )


def robot_reward(cfg: OnlineConfig, robot: Robot) -> Callable[[dict[str, Any]], tuple[float, bool]] | None:
    source = cfg.reward.source
    if source == "none":
        log.warning("reward.source=none: online episodes get zero reward until they are labelled")
        return None
    if source in POST_EPISODE_CHECK_TASKS:
        return None  # known only after the episode: robot_episode_check
    if source == "robot":
        task_reward = getattr(robot, "task_reward", None)
        if not callable(task_reward):
            raise ValueError(
                f"reward.source=robot: {cfg.robot.type} computes no reward (no task_reward()); use "
                "reward.source=colour (push tasks) or none"
            )
        return task_reward
    mask = rectangle_mask(_camera_shape(cfg, robot), *cfg.reward.mask)
    detector = LuvColourDetector(target_uv=tuple(cfg.reward.target_uv), max_angle=cfg.reward.max_angle)

    def colour_reward(observation: dict[str, Any]) -> tuple[float, bool]:
        solved = bool(detector(observation[cfg.reward.camera], mask))
        return float(solved), solved

    return colour_reward


def _camera_shape(cfg: OnlineConfig, robot: Robot) -> tuple[int, int]:
    camera = cfg.reward.camera
    shape = robot.observation_features.get(camera)
    if not isinstance(shape, tuple):
        cameras = [k for k, v in robot.observation_features.items() if isinstance(v, tuple)]
        raise ValueError(f"reward.camera: expected one of the robot's cameras {cameras}, got {camera!r}")
    return shape[:2]


def robot_episode_check(cfg: OnlineConfig, robot: Robot) -> EpisodeCheck | None:
    """reward.source=drop_check / upright_check: the task's post-episode test on the robot, then
    the back-fill of the episode's rewards from its TCP heights (and, in-hand, MCP joints; see
    lerobot_modem.rewards.backfill)."""
    r = cfg.reward
    if r.source not in POST_EPISODE_CHECK_TASKS:
        return None
    needed = ["tcp.z"] + (list(MCP_NAMES) if r.source == "upright_check" else [])
    missing = [k for k in needed if k not in robot.observation_features]
    if missing:
        raise ValueError(f"reward.source={r.source}: {cfg.robot.type} reports no {missing} to back-fill from")
    return _upright_check(cfg, robot) if r.source == "upright_check" else _drop_check(cfg, robot)


def _tcp_heights(states: list[dict[str, float]], table_z: float) -> np.ndarray:
    return heights_above_table(np.array([s["tcp.z"] for s in states]), table_z)


def _drop_check(cfg: OnlineConfig, robot: Robot) -> EpisodeCheck:
    from lerobot_modem.robots.procedures import bin_pick_drop_check

    r = cfg.reward
    mask = window_mask(_camera_shape(cfg, robot), *r.window)
    detector = ImageDifferenceDetector(threshold=r.drop_threshold)
    drop, away = np.asarray(r.drop_position, dtype=np.float64), np.asarray(r.away_position, dtype=np.float64)

    def drop_check(states: list[dict[str, float]]) -> tuple[np.ndarray, bool]:
        held = bin_pick_drop_check(robot, r.camera, mask, drop, away, detector)
        log.info("drop test: the block was %s", "held (success)" if held else "not held")
        return backfill_pick_rewards(_tcp_heights(states, r.table_z), held, r.low_height), held

    return drop_check


def _upright_check(cfg: OnlineConfig, robot: Robot) -> EpisodeCheck:
    from lerobot_modem.robots.procedures import in_hand_upright_check

    r = cfg.reward
    mask = rectangle_mask(_camera_shape(cfg, robot), *r.mask)
    detector = UprightDepthDetector(max_depth_m=r.upright_max_depth, min_pixels=r.upright_min_pixels)
    away = np.asarray(r.away_position, dtype=np.float64)

    def upright_check(states: list[dict[str, float]]) -> tuple[np.ndarray, bool]:
        upright = in_hand_upright_check(robot, r.camera, mask, away, detector)
        mcp_open = mcp_joints_open(np.array([[s[k] for k in MCP_NAMES] for s in states]), r.mcp_open_below)
        log.info("upright test: the bottle %s", "stands (success)" if upright else "does not stand")
        return backfill_in_hand_rewards(
            _tcp_heights(states, r.table_z), mcp_open, upright, r.low_height
        ), upright

    return upright_check
