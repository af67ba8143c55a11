"""Franka + D'Manus as one LeRobot `Robot`: the in-hand task's 15-D action and 41-D proprioception.

The arm part of the action goes through modem_franka (shared pipeline, safety layer); the ten
hand targets leave the same pipeline in radians (not smoothed, as in the sim) and go to the hand,
which clips them to the joint ranges before writing. Proprioception follows the sim's in-hand
layout: arm q (7), hand q (10), arm qd (7), hand qd (10), TCP position (3), TCP quaternion (4).
"""

from __future__ import annotations

from functools import cached_property
from typing import Any

from lerobot.robots.robot import Robot
from lerobot.utils.errors import DeviceAlreadyConnectedError, DeviceNotConnectedError

from lerobot_modem.robots import live
from lerobot_modem.robots.cameras import camera_features
from lerobot_modem.robots.dmanus import ModemDManus, ModemDManusConfig
from lerobot_modem.robots.franka import ModemFranka
from lerobot_modem.robots.franka.config_modem_franka import ModemFrankaConfig
from lerobot_modem.robots.franka_dmanus.config_modem_franka_dmanus import ModemFrankaDManusConfig


def arm_hand_proprioception_names(hand_joints: tuple[str, ...] | list[str]) -> tuple[str, ...]:
    """The in-hand task's `agent_pos` layout (41-D with the 10-joint hand): arm and hand joint
    positions, their velocities, TCP position and quaternion w-x-y-z."""
    return (
        *(f"joint{i}.pos" for i in range(1, 8)),
        *(f"{j}.pos" for j in hand_joints),
        *(f"joint{i}.vel" for i in range(1, 8)),
        *(f"{j}.vel" for j in hand_joints),
        *("tcp.x", "tcp.y", "tcp.z", "tcp.qw", "tcp.qx", "tcp.qy", "tcp.qz"),
    )


class ModemFrankaDManus(Robot):
    config_class = ModemFrankaDManusConfig
    name = "modem_franka_dmanus"

    def __init__(self, config: ModemFrankaDManusConfig) -> None:
        super().__init__(config)
        self.config = config
        arm_fields = {k: getattr(config, k) for k in ModemFrankaConfig.__dataclass_fields__}
        self.arm = ModemFranka(ModemFrankaConfig(**arm_fields))
        self.hand = ModemDManus(
            ModemDManusConfig(
                id=config.hand_calibration_id or config.id,
                calibration_dir=config.calibration_dir,
                port=config.hand_port,
                motor_model=config.hand_motor_model,
                max_relative_target=config.hand_max_relative_target,
                inverted_joints=list(config.hand_inverted_joints),
            )
        )
        self.cameras = self.arm.cameras
        self._last_observation: dict[str, Any] | None = None
        self.spec = self.arm.spec
        self.joints = self.hand.joints

    @cached_property
    def proprioception_names(self) -> tuple[str, ...]:
        return arm_hand_proprioception_names(self.joints)

    @cached_property
    def observation_features(self) -> dict[str, type | tuple]:
        return {**dict.fromkeys(self.proprioception_names, float), **camera_features(self.config.cameras)}

    @cached_property
    def action_features(self) -> dict[str, type]:
        return dict.fromkeys(self.spec.names, float)

    @property
    def is_connected(self) -> bool:
        return self.arm.is_connected and self.hand.is_connected

    @property
    def is_calibrated(self) -> bool:
        return self.hand.is_calibrated

    @property
    def safety_violations(self) -> int:
        return self.arm.safety_violations

    @property
    def last_observation(self) -> dict[str, Any] | None:
        return self._last_observation

    @property
    def last_command(self):
        """The arm's last commanded target (position, yaw, hand joints), as modem_franka's."""
        return self.arm.last_command

    def wait_until_still(self, timeout_s: float = 5.0) -> bool:
        """Block until the arm reaches its last target (the scripted moves of lerobot_modem.robots.procedures)."""
        return self.arm.wait_until_still(timeout_s)

    def calibrate(self) -> None:
        self.hand.calibrate()

    def configure(self) -> None:
        self.arm.configure()
        self.hand.configure()

    def connect(self, calibrate: bool = True) -> None:
        if self.is_connected:
            raise DeviceAlreadyConnectedError(f"{self} is already connected")
        self._last_observation = None
        self.hand.connect(calibrate=calibrate)  # no motion: the hand only takes torque
        try:
            self.arm.connect()
        except BaseException:
            self.hand.disconnect()
            raise
        live.register(self)  # teleoperators read this robot, not its arm alone

    def get_observation(self) -> dict[str, Any]:
        self._require_connected()
        arm = self.arm.get_observation()
        hand = self.hand.get_observation()
        merged = {**arm, **hand}
        obs = {name: merged[name] for name in self.proprioception_names}
        obs |= {key: arm[key] for key in camera_features(self.config.cameras)}
        self._last_observation = obs
        return obs

    def send_action(self, action: dict[str, Any]) -> dict[str, float]:
        """Arm through modem_franka's safety layer; hand targets (rad) from the same pipeline."""
        self._require_connected()
        sent = self.arm.send_action(action)
        hand_sent = self.hand.send_action(
            {f"{j}.pos": float(v) for j, v in zip(self.joints, self.arm.last_command.hand, strict=True)}
        )
        # report the hand part as it was written (after joint limits and the per-step cap)
        low, high = self.hand.joint_low, self.hand.joint_high
        for k, j in enumerate(self.joints):
            sent[j] = float(2.0 * (hand_sent[f"{j}.pos"] - low[k]) / (high[k] - low[k]) - 1.0)
        return sent

    def disconnect(self) -> None:
        if not self.is_connected:
            raise DeviceNotConnectedError(f"{self} is not connected")
        live.unregister(self)
        try:
            self.arm.disconnect()  # motion stops first
        finally:
            self.hand.disconnect()

    def _require_connected(self) -> None:
        if not self.is_connected:
            raise DeviceNotConnectedError(f"{self} is not connected; call connect() first")
