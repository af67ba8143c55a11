"""Scripted experts (lerobot_modem.envs.experts) as a LeRobot `Teleoperator` on a real robot.

The experts are written against the simulated task's state; `RobotTaskView` gives them the same
attributes from the robot's proprioception (TCP position and yaw) plus the object state the
script believes in: the pose the scripted reset left the object in, carried along with the TCP
once the gripper has closed on it and released where the gripper opens. `get_action` returns the
robot's normalised action dict, so `lerobot-record --robot.type=modem_franka
--teleop.type=modem_scripted_expert` records hand-coded demos.

On `--robot.type=modem_sim` there is nothing to believe: the expert reads the simulated task's
state (as `lerobot-modem-record` does), for every task, and restarts at every scene the robot
draws (its `scene_resets`) instead of counting episode steps.
"""

from __future__ import annotations

import logging
from functools import cached_property

import numpy as np
from lerobot.teleoperators.teleoperator import Teleoperator
from lerobot.utils.errors import DeviceAlreadyConnectedError, DeviceNotConnectedError

from lerobot_modem.control import action_space_for, normalise_target
from lerobot_modem.envs.experts import make_expert
from lerobot_modem.robots.franka.geometry import yaw_of_quat_wxyz
from lerobot_modem.robots.live import live_robot
from lerobot_modem.robots.sim.modem_sim import ModemSim
from lerobot_modem.teleoperators.scripted_expert.config_modem_scripted_expert import (
    ROBOT_SCRIPTED_TASKS,
    ModemScriptedExpertConfig,
)

logger = logging.getLogger(__name__)

GRASP_RADIUS = 0.02  # TCP within this of the object's axis (xy) when the gripper closes: it holds it
GRASP_HEIGHT = 0.03  # ... and at most this far above its centre


class RobotTaskView:
    """What a scripted expert reads from a sim env, taken from the robot and the believed object."""

    def __init__(self, task: str, object_position, object_yaw: float, goal_position) -> None:
        self.action_spec = action_space_for(task)
        self.object_position = np.asarray(object_position, dtype=np.float64).copy()
        self.object_yaw = float(object_yaw)
        self.goal_position = np.asarray(goal_position, dtype=np.float64).copy()
        self.ee_position = np.zeros(3)
        self.ee_yaw = 0.0
        self._rest_z = float(self.object_position[2])
        self._grasp_offset: np.ndarray | None = None

    @property
    def unwrapped(self) -> RobotTaskView:
        return self

    @property
    def holding(self) -> bool:
        return self._grasp_offset is not None

    def update(self, observation: dict, gripper_closed: bool) -> None:
        """New measurements; the believed object follows a closed gripper that caught it."""
        self.ee_position = np.array([observation["tcp.x"], observation["tcp.y"], observation["tcp.z"]])
        quat = np.array([observation[k] for k in ("tcp.qw", "tcp.qx", "tcp.qy", "tcp.qz")])
        self.ee_yaw = yaw_of_quat_wxyz(quat)
        offset = self.object_position - self.ee_position
        if gripper_closed and self._grasp_offset is None:
            if np.linalg.norm(offset[:2]) < GRASP_RADIUS and -offset[2] < GRASP_HEIGHT:
                self._grasp_offset = offset
        elif not gripper_closed and self._grasp_offset is not None:
            self._grasp_offset = None
            self.object_position[2] = self._rest_z  # dropped: it falls back into the bin
        if self._grasp_offset is not None:
            self.object_position = self.ee_position + self._grasp_offset

    def normalise(self, position, yaw=None, gripper=None, hand=None) -> np.ndarray:
        return normalise_target(self.action_spec, position, yaw, gripper, hand)


class ModemScriptedExpert(Teleoperator):
    """Teleoperator whose "operator" is the task's scripted expert (see the module docstring)."""

    config_class = ModemScriptedExpertConfig
    name = "modem_scripted_expert"

    def __init__(self, config: ModemScriptedExpertConfig) -> None:
        super().__init__(config)
        self.config = config
        self.spec = action_space_for(config.task)
        self.expert = make_expert(config.task, noise_std=config.noise_std)
        self.view: RobotTaskView | None = None
        self._connected = False
        self._step = 0
        self._gripper_closed = False
        self._scene: int | None = None  # modem_sim: the robot's scene the expert was reset for
        self._episodes = 0

    @cached_property
    def action_features(self) -> dict[str, type]:
        return dict.fromkeys(self.spec.names, float)

    @cached_property
    def feedback_features(self) -> dict:
        return {}

    @property
    def is_connected(self) -> bool:
        return self._connected

    def connect(self, calibrate: bool = True) -> None:
        if self._connected:
            raise DeviceAlreadyConnectedError(f"{self} is already connected")
        self._connected = True
        self._step = 0
        self._scene, self._episodes = None, 0

    @property
    def is_calibrated(self) -> bool:
        return True

    def calibrate(self) -> None:
        """Nothing to calibrate: the operator is a script."""

    def configure(self) -> None:
        """Nothing to configure."""

    def get_action(self) -> dict[str, float]:
        if not self._connected:
            raise DeviceNotConnectedError(f"{self} is not connected")
        robot = live_robot(self.config.robot_id)
        if list(robot.action_features) != list(self.spec.names):
            raise ValueError(
                f"robot {robot.name} takes actions {list(robot.action_features)}, but the {self.config.task} "
                f"expert emits {list(self.spec.names)}: set --robot.task={self.config.task}"
            )
        if isinstance(robot, ModemSim):
            return self._sim_action(robot)
        if self.config.task not in ROBOT_SCRIPTED_TASKS:
            raise ValueError(
                f"the {self.config.task} expert needs the object's state, which only the simulator "
                f"has; on a real robot ({robot.name}) the scripted expert does {ROBOT_SCRIPTED_TASKS}: "
                f"record {self.config.task} on --robot.type=modem_sim"
            )
        observation = robot.last_observation
        if observation is None:
            raise RuntimeError(f"{robot} has no observation yet; call robot.get_observation() first")
        period = self.config.episode_steps + self.config.reset_steps
        if self._step % period == 0:  # a new episode: the reset put the object back
            self.expert.reset(self.config.seed)
            cfg = self.config
            self.view = RobotTaskView(cfg.task, cfg.object_position, cfg.object_yaw, cfg.goal_position)
            self._gripper_closed = False
        in_reset = self._step % period >= self.config.episode_steps
        self._step += 1
        self.view.update(observation, self._gripper_closed)
        if in_reset:  # open and go back up over the object
            hover = np.array([*self.view.object_position[:2], self.expert.hover_height])
            action = self.view.normalise(hover, self.view.ee_yaw, gripper=0.0)
        else:
            action = self.expert.act(self.view)
        if self.spec.has_gripper:
            self._gripper_closed = bool(action[self.spec.names.index("gripper")] > 0.0)
        return dict(zip(self.spec.names, action.astype(float).tolist(), strict=True))

    def _sim_action(self, robot: ModemSim) -> dict[str, float]:
        """The expert on the simulated task itself; a new scene of the robot is a new episode."""
        if robot.config.task != self.config.task:
            raise ValueError(
                f"modem_sim simulates {robot.config.task}, but the expert scripts {self.config.task}: "
                f"set --robot.task={self.config.task}"
            )
        if self._scene is None and robot.config.episode_steps is None:
            logger.warning(
                "modem_sim has no --robot.episode_steps: every recorded episode goes on in the first "
                "scene; set --robot.episode_steps=<episode_time_s x fps> and --robot.reset_steps="
                "<reset_time_s x fps> for a fresh scene per episode"
            )
        if self._scene != robot.scene_resets:
            self._scene = robot.scene_resets
            self.expert.reset(self.config.seed + self._episodes)
            self._episodes += 1
        self._step += 1
        action = self.expert.act(robot.task_env)
        return dict(zip(self.spec.names, action.astype(float).tolist(), strict=True))

    def send_feedback(self, feedback: dict) -> None:
        """The script takes no feedback."""

    def disconnect(self) -> None:
        if not self._connected:
            raise DeviceNotConnectedError(f"{self} is not connected")
        self._connected = False
