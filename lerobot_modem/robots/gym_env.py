"""A connected modem robot as a gymnasium env, in the simulated tasks' observation/info format.

The online engine drives envs; this wrapper lets it drive the real robot (or the robot against
franka-sim) with the same keys as the MuJoCo tasks: `agent_pos` (proprioception), `pixels`
(`<camera>` and `<camera>_depth` uint8), `info["is_success"]`, `info["safety_violation"]` and
`info["safety_episode_violations"]` (every robot fault counts), plus the real-time bookkeeping
the sim has no need for: each step is paced to the control period (12.5 Hz), and a step that
overruns its deadline is reported (`info["deadline_missed"]`, `info["episode_deadline_misses"]`),
never hidden.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from lerobot.robots.robot import Robot

from lerobot_modem.tasks import (
    CONTROL_PERIOD_S,  # 12.5 Hz, as the simulated tasks and the official real-robot loop
)

# reward_fn(observation) -> (reward, solved); e.g. the LUV detector on a camera frame (push tasks)
RewardFn = Callable[[dict[str, Any]], tuple[float, bool]]
# episode_check(states) -> (rewards (T,), solved): the post-episode test of the tasks whose reward
# is only known afterwards (the bin-pick drop test, the in-hand upright test); states: the T
# per-step proprioception dicts
EpisodeCheck = Callable[[list[dict[str, float]]], tuple[np.ndarray, bool]]


class RobotTaskEnv(gym.Env):
    """Args:
    robot: a connected modem robot (modem_franka, modem_franka_dmanus).
    episode_length: control steps per episode (truncation).
    reward_fn: per-step sparse reward and success from the observation; None gives 0 / False
        (tasks whose reward is back-filled after the episode, see lerobot_modem.rewards).
    episode_check: run after the last step of an episode (the robot may move): its per-step
        rewards go into that step's `info["episode_rewards"]` (the online engine stores them in
        place of the zeros returned meanwhile) and its verdict into `info["is_success"]`.
    control_period_s: pacing of `step` (deadline per step).
    deadline_tolerance_s: lateness beyond the period that still counts as on time.
    task_description: the task's text (LeRobot's `task`).
    """

    metadata = {"render_modes": []}  # noqa: RUF012

    def __init__(
        self,
        robot: Robot,
        episode_length: int,
        reward_fn: RewardFn | None = None,
        control_period_s: float = CONTROL_PERIOD_S,
        deadline_tolerance_s: float = 0.01,
        task_description: str = "",
        episode_check: EpisodeCheck | None = None,
    ) -> None:
        if not robot.is_connected:
            raise ValueError("robot must be connected before it is wrapped as an env")
        if episode_length < 1 or control_period_s <= 0 or deadline_tolerance_s < 0:
            raise ValueError(
                "episode_length must be >= 1, control_period_s > 0 and deadline_tolerance_s >= 0, got "
                f"{episode_length}, {control_period_s}, {deadline_tolerance_s}"
            )
        self.robot, self.episode_length, self.reward_fn = robot, episode_length, reward_fn
        self.episode_check = episode_check
        self._states: list[dict[str, float]] = []
        self.control_period_s, self.deadline_tolerance_s = control_period_s, deadline_tolerance_s
        self.task_description = self.task = task_description
        features = robot.observation_features
        self._state_keys = [k for k, v in features.items() if v is float]
        self._image_keys = [k for k, v in features.items() if isinstance(v, tuple)]
        self._action_keys = list(robot.action_features)
        obs_space: dict[str, spaces.Space] = {
            "agent_pos": spaces.Box(-np.inf, np.inf, shape=(len(self._state_keys),), dtype=np.float32)
        }
        if self._image_keys:
            obs_space["pixels"] = spaces.Dict(
                {k: spaces.Box(0, 255, shape=features[k], dtype=np.uint8) for k in self._image_keys}
            )
        self.observation_space = spaces.Dict(obs_space)
        self.action_space = spaces.Box(-1.0, 1.0, shape=(len(self._action_keys),), dtype=np.float32)
        self._elapsed = 0
        self._deadline = 0.0
        self._episode_start_violations = 0
        self._deadline_misses = 0

    def reset(self, *, seed: int | None = None, options: dict | None = None) -> tuple[dict, dict]:
        super().reset(seed=seed)
        home = getattr(self.robot, "home", None)
        if callable(home):
            home()  # the scripted part of a reset; object resets are the task's (docs/hardware.md)
        self._elapsed, self._deadline_misses, self._states = 0, 0, []
        self._episode_start_violations = self.robot.safety_violations
        raw = self.robot.get_observation()
        self._deadline = time.perf_counter() + self.control_period_s
        return self._format(raw), self._info(raw, step_violations=0, missed=False, duration=0.0)

    def step(self, action: np.ndarray) -> tuple[dict, float, bool, bool, dict]:
        start = time.perf_counter()
        values = np.asarray(action, dtype=np.float64).reshape(-1)
        if values.shape != (len(self._action_keys),):
            raise ValueError(
                f"action must have shape ({len(self._action_keys)},) for {self._action_keys}, got {values.shape}"
            )
        before = self.robot.safety_violations
        self.robot.send_action(dict(zip(self._action_keys, values.tolist(), strict=True)))
        now = time.perf_counter()
        if now < self._deadline:
            time.sleep(self._deadline - now)
        raw = self.robot.get_observation()
        finished = time.perf_counter()
        missed = finished > self._deadline + self.deadline_tolerance_s
        self._deadline_misses += int(missed)
        # pace from the schedule, but never try to catch up a backlog with a burst of steps
        self._deadline = max(self._deadline + self.control_period_s, finished)
        self._elapsed += 1
        reward, solved = self.reward_fn(raw) if self.reward_fn is not None else (0.0, False)
        info = self._info(raw, self.robot.safety_violations - before, missed, finished - start, solved)
        truncated = self._elapsed >= self.episode_length
        if self.episode_check is not None:
            self._states.append({k: float(raw[k]) for k in self._state_keys})
            if truncated:
                rewards, solved = self.episode_check(self._states)
                rewards = np.asarray(rewards, dtype=np.float32)
                if rewards.shape != (len(self._states),):
                    raise ValueError(
                        f"episode_check must return one reward per step ({len(self._states)}), got {rewards.shape}"
                    )
                info.update(episode_rewards=rewards, is_success=bool(solved))
                reward = float(rewards[-1])
        return self._format(raw), float(reward), False, truncated, info

    def close(self) -> None:
        if self.robot.is_connected:
            self.robot.disconnect()

    def _format(self, raw: dict[str, Any]) -> dict[str, Any]:
        obs: dict[str, Any] = {"agent_pos": np.array([raw[k] for k in self._state_keys], dtype=np.float32)}
        if self._image_keys:
            obs["pixels"] = {k: np.asarray(raw[k], dtype=np.uint8) for k in self._image_keys}
        return obs

    def _info(self, raw, step_violations: int, missed: bool, duration: float, solved: bool = False) -> dict:
        return {
            "is_success": bool(solved),
            "safety_violation": step_violations > 0,
            "safety_episode_violations": self.robot.safety_violations - self._episode_start_violations,
            "deadline_missed": bool(missed),
            "episode_deadline_misses": self._deadline_misses,
            "step_duration_s": float(duration),
        }
