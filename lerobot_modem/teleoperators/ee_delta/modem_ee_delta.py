"""Delta end-effector teleoperators (LeRobot's gamepad, keyboard_ee) as our absolute EE action.

The target starts at the robot's measured TCP (and yaw) at the first action of a connection and
moves by `step_m` per unit delta per step; it is kept inside the task's workspace box, so holding a
key against a wall does not wind up a target far outside. The robot's own safety layer applies
on top, as for any action. A robot that draws a new scene by itself (modem_sim with episode_steps:
its `scene_resets` changes) moved the arm home, so the target starts again from the measured TCP.
"""

from __future__ import annotations

from functools import cached_property
from typing import Any

import numpy as np
from lerobot.teleoperators.teleoperator import Teleoperator
from lerobot.teleoperators.utils import make_teleoperator_from_config
from lerobot.utils.errors import DeviceAlreadyConnectedError, DeviceNotConnectedError

from lerobot_modem.control import EECommand, action_space_for, clip_to_workspace, normalise_command
from lerobot_modem.robots.franka.geometry import yaw_of_quat_wxyz
from lerobot_modem.robots.live import live_robot
from lerobot_modem.teleoperators.ee_delta.config_modem_ee_delta import ModemEEDeltaConfig

GRIPPER_CLOSE, GRIPPER_STAY, GRIPPER_OPEN = 0, 1, 2  # LeRobot's gamepad / keyboard_ee convention


class ModemEEDelta(Teleoperator):
    config_class = ModemEEDeltaConfig
    name = "modem_ee_delta"

    def __init__(self, config: ModemEEDeltaConfig, source: Teleoperator | None = None) -> None:
        """`source` replaces the teleoperator built from `config.source_type` (scripts, tests)."""
        super().__init__(config)
        self.config = config
        self.spec = action_space_for(config.task)
        self.source = source if source is not None else make_teleoperator_from_config(config.source_config())
        self._target: EECommand | None = None
        self._scene: int | None = None

    @cached_property
    def action_features(self) -> dict[str, type]:
        return dict.fromkeys(self.spec.names, float)

    @cached_property
    def feedback_features(self) -> dict:
        return {}

    @property
    def is_connected(self) -> bool:
        return self.source.is_connected

    def connect(self, calibrate: bool = True) -> None:
        if self.is_connected:
            raise DeviceAlreadyConnectedError(f"{self} is already connected")
        self.source.connect(calibrate=calibrate)
        self._target = None

    @property
    def is_calibrated(self) -> bool:
        return self.source.is_calibrated

    def calibrate(self) -> None:
        self.source.calibrate()

    def configure(self) -> None:
        self.source.configure()

    def get_action(self) -> dict[str, float]:
        if not self.is_connected:
            raise DeviceNotConnectedError(f"{self} is not connected")
        deltas = self.source.get_action()
        missing = [k for k in ("delta_x", "delta_y", "delta_z") if k not in deltas]
        if missing:
            raise ValueError(
                f"{self.config.source_type} gives {sorted(deltas)}, not the deltas {missing}; "
                "use a delta end-effector teleoperator (gamepad, keyboard_ee)"
            )
        robot = live_robot(self.config.robot_id)
        scene = getattr(robot, "scene_resets", None)
        if self._target is None or scene != self._scene:
            self._target, self._scene = self._start_target(robot), scene
        step = self.config.step_m * np.array([float(deltas[k]) for k in ("delta_x", "delta_y", "delta_z")])
        self._target.position = clip_to_workspace(self._target.position + step, self.spec)
        gripper = int(round(float(deltas.get("gripper", GRIPPER_STAY))))
        if gripper == GRIPPER_CLOSE:
            self._target.gripper = 1.0
        elif gripper == GRIPPER_OPEN:
            self._target.gripper = 0.0
        action = normalise_command(self._target, self.spec)
        return dict(zip(self.spec.names, action.astype(float).tolist(), strict=True))

    def get_teleop_events(self) -> dict[str, Any]:
        events = getattr(self.source, "get_teleop_events", None)
        return events() if callable(events) else {}

    def send_feedback(self, feedback: dict) -> None:
        self.source.send_feedback(feedback)

    def disconnect(self) -> None:
        if not self.is_connected:
            raise DeviceNotConnectedError(f"{self} is not connected")
        self.source.disconnect()

    def _start_target(self, robot) -> EECommand:
        if list(robot.action_features) != list(self.spec.names):
            raise ValueError(
                f"robot {robot.name} takes actions {list(robot.action_features)}, but modem_ee_delta "
                f"(task {self.config.task}) emits {list(self.spec.names)}: set --teleop.task to the robot's task"
            )
        observation = robot.last_observation
        if observation is None:
            raise RuntimeError("the robot has no observation yet; call robot.get_observation() first")
        position = np.array([observation["tcp.x"], observation["tcp.y"], observation["tcp.z"]])
        quat = np.array([observation[k] for k in ("tcp.qw", "tcp.qx", "tcp.qy", "tcp.qz")])
        yaw = yaw_of_quat_wxyz(quat) if self.spec.yaw_range is not None else self.spec.fixed_yaw
        closure = 0.0 if self.spec.has_gripper else self.spec.gripper_fixed_closure
        return EECommand(
            position=clip_to_workspace(position, self.spec),
            yaw=yaw,
            gripper=closure,
            hand=np.zeros(len(self.spec.hand_joint_names)),
        )
