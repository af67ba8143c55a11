"""A simulated task behind LeRobot's `Robot` interface, with the real robots' features.

Observation and action features are those of the real robot for the task (modem_franka's
proprioception names, or modem_franka_dmanus's for in-hand; the task's action names), so data and
policies move between `modem_sim` and the hardware unchanged. Safety violations are the
simulator's monitor counts (demanded torque, contact force, joint velocity), accumulated like the
real robots' fault counter. The task's own sparse reward is exposed by `task_reward()`: the
simulator's ground truth standing in for a reward detector.

For `lerobot-record` / `lerobot-replay` it has what they read from a robot: `cameras` (the rendered
views), `observation_features` / `action_features`, `last_observation`, and it joins
`lerobot_modem.robots.live` while connected, so `modem_scripted_expert` and `modem_ee_delta` find
it. With `episode_steps` set it draws the next scene at every episode start (`scene_resets` counts
them; the teleoperators restart there), since nobody resets a simulated scene by hand.
"""

from __future__ import annotations

from functools import cached_property
from typing import Any

import gymnasium as gym
import numpy as np
from lerobot.robots.robot import Robot

from lerobot_modem.control.task_spaces import HAND_JOINT_NAMES, TASK_ACTION_SPACES
from lerobot_modem.robots import live
from lerobot_modem.robots.franka.modem_franka import PROPRIOCEPTION_NAMES
from lerobot_modem.robots.franka_dmanus.modem_franka_dmanus import arm_hand_proprioception_names
from lerobot_modem.robots.sim.config_modem_sim import ModemSimConfig
from lerobot_modem.tasks import task as task_spec


class ModemSim(Robot):
    config_class = ModemSimConfig
    name = "modem_sim"

    def __init__(self, config: ModemSimConfig) -> None:
        super().__init__(config)
        self.config = config
        self.spec = TASK_ACTION_SPACES[config.task]
        self.env: gym.Env | None = None
        self._obs: dict[str, Any] | None = None
        self._violations = 0
        self._episode_violations = 0
        self._reward, self._solved = 0.0, False
        self._resets = 0
        self._observations = 0
        self.last_observation: dict[str, Any] | None = None

    @cached_property
    def proprioception_names(self) -> tuple[str, ...]:
        if self.config.task == "in_hand_reorient":
            return arm_hand_proprioception_names(HAND_JOINT_NAMES)
        return PROPRIOCEPTION_NAMES

    @cached_property
    def camera_names(self) -> tuple[str, ...]:
        if self.config.cameras:
            return tuple(self.config.cameras)
        return task_spec(self.config.task).cameras

    @cached_property
    def observation_features(self) -> dict[str, type | tuple]:
        size = self.config.image_size
        images: dict[str, tuple] = {}
        for cam in self.camera_names:
            images[cam] = (size, size, 3)
            if self.config.depth:
                images[f"{cam}_depth"] = (size, size, 1)
        return {**dict.fromkeys(self.proprioception_names, float), **images}

    @cached_property
    def cameras(self) -> dict[str, tuple]:
        """The rendered image streams (LeRobot's recorder sizes its image writer by their number)."""
        return {k: v for k, v in self.observation_features.items() if isinstance(v, tuple)}

    @property
    def task_env(self) -> gym.Env:
        """The simulated task (unwrapped): privileged state for the scripted experts."""
        self._require()
        return self.env

    @property
    def scene_resets(self) -> int:
        """How many scenes were drawn since construction (connect, `home()`, episode starts)."""
        return self._resets

    @cached_property
    def action_features(self) -> dict[str, type]:
        return dict.fromkeys(self.spec.names, float)

    @property
    def is_connected(self) -> bool:
        return self.env is not None

    @property
    def is_calibrated(self) -> bool:
        return True

    @property
    def safety_violations(self) -> int:
        return self._violations

    def calibrate(self) -> None:
        pass

    def configure(self) -> None:
        pass

    def connect(self, calibrate: bool = True) -> None:
        import lerobot_modem.envs  # noqa: F401  (gymnasium ids)

        if self.env is not None:
            raise RuntimeError(f"{self} is already connected")
        env = gym.make(
            f"lerobot_modem/{self.config.task}-v0",
            obs_type="pixels",
            cameras=list(self.camera_names),
            image_size=self.config.image_size,
            depth=self.config.depth,
            render_mode=None,
        ).unwrapped
        dim = env.observation_space["agent_pos"].shape[0]
        if dim != len(self.proprioception_names):
            env.close()
            raise RuntimeError(
                f"modem_sim {self.config.task}: the scene has {dim} proprioception values but the "
                f"robot layout names {len(self.proprioception_names)}"
            )
        self.env = env
        self._observations = 0
        self.home()
        live.register(self)

    def home(self) -> None:
        """The scripted reset: a fresh scene from the next seed, the arm at its home posture."""
        self._require()
        self._obs, _ = self.env.reset(seed=self.config.seed + self._resets)
        self._resets += 1
        self._episode_violations = 0
        self._reward, self._solved = 0.0, False

    def get_observation(self) -> dict[str, Any]:
        self._require()
        period = (
            None if self.config.episode_steps is None else self.config.episode_steps + self.config.reset_steps
        )
        if period is not None and self._observations > 0 and self._observations % period == 0:
            self.home()  # a new episode of lerobot-record: the scripted reset
        self._observations += 1
        obs = dict(zip(self.proprioception_names, self._obs["agent_pos"].tolist(), strict=True))
        for key, image in self._obs.get("pixels", {}).items():
            obs[key] = image.copy()
        self.last_observation = obs
        return obs

    def send_action(self, action: dict[str, Any]) -> dict[str, float]:
        self._require()
        values = self.spec.vector_from(action, self.name).astype(np.float32)
        self._obs, reward, _, _, info = self.env.step(values)  # the task's pipeline rejects NaN
        episode = int(info["safety_episode_violations"])
        self._violations += episode - self._episode_violations
        self._episode_violations = episode
        self._reward, self._solved = float(reward), bool(info["is_success"])
        return dict(zip(self.action_features, values.tolist(), strict=True))

    def task_reward(self, observation: dict[str, Any] | None = None) -> tuple[float, bool]:
        """The simulator's sparse reward and success after the last action."""
        return self._reward, self._solved

    def disconnect(self) -> None:
        live.unregister(self)
        if self.env is not None:
            self.env.close()
            self.env = None

    def _require(self) -> None:
        if self.env is None:
            raise RuntimeError(f"{self} is not connected; call connect() first")
