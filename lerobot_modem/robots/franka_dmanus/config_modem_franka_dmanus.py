"""`--robot.type=modem_franka_dmanus`: the Franka arm carrying the D'Manus hand (in-hand task)."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from lerobot.robots.config import RobotConfig

from lerobot_modem.robots.franka.config_modem_franka import ModemFrankaConfig
from lerobot_modem.utils.config_errors import shows_config_errors


@RobotConfig.register_subclass("modem_franka_dmanus")
@shows_config_errors
@dataclass
class ModemFrankaDManusConfig(ModemFrankaConfig):
    """All of modem_franka's fields (task defaults to in_hand_reorient, no Franka Hand) plus the hand's.

    Attributes:
        hand_port: serial port of the hand's U2D2.
        hand_motor_model: Dynamixel model of the hand's ten servos.
        hand_max_relative_target: per-step cap of each hand joint target (rad); None disables it.
        hand_inverted_joints: hand joints whose motor turns the other way.
        hand_calibration_id: id of the hand's calibration file (default: this robot's id).
    """

    task: str = "in_hand_reorient"
    gripper: bool = False
    hand_port: str = "/dev/ttyUSB0"
    hand_motor_model: str = "xm430-w350"
    hand_max_relative_target: float | None = 5.0  # official: 5 rad/step, effectively unlimited
    hand_inverted_joints: list[str] = field(default_factory=list)
    hand_calibration_id: str | None = None

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.task != "in_hand_reorient":
            raise ValueError(
                f"task must be 'in_hand_reorient' for the arm with the D'Manus, got {self.task!r}"
            )
        if self.gripper:
            raise ValueError("gripper must be false: the D'Manus replaces the Franka Hand")
        if self.hand_max_relative_target is not None and not (
            math.isfinite(self.hand_max_relative_target) and self.hand_max_relative_target > 0
        ):
            raise ValueError(
                f"hand_max_relative_target must be > 0 rad or None, got {self.hand_max_relative_target}"
            )
