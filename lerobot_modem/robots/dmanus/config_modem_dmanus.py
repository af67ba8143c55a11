"""`--robot.type=modem_dmanus`: the 10-DoF D'Manus hand on one Dynamixel bus."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from lerobot.motors.dynamixel.tables import MODEL_NUMBER_TABLE
from lerobot.robots.config import RobotConfig

from lerobot_modem.utils.config_errors import shows_config_errors

# Official wiring (docs/official_code.md#dmanus-wiring): thumb 30-33, index (FF) 20-22, pinky (PF) 10-12, in the
# order of the in-hand task's hand joints (control.task_spaces.HAND_JOINT_NAMES).
DMANUS_MOTOR_IDS: dict[str, int] = {
    "tf_adb": 30,
    "tf_mcp": 31,
    "tf_pip": 32,
    "tf_dip": 33,
    "ff_adb": 20,
    "ff_mcp": 21,
    "ff_pip": 22,
    "pf_adb": 10,
    "pf_mcp": 11,
    "pf_pip": 12,
}


@RobotConfig.register_subclass("modem_dmanus")
@shows_config_errors
@dataclass
class ModemDManusConfig(RobotConfig):
    """D'Manus hand: 10 X-series servos in position mode, protocol 2.0, one U2D2 port.

    Joint values are radians from the calibration pose (fingers straight, spreads centred), the
    units of the in-hand task's hand joint targets; joint limits are that task's joint ranges and
    are enforced before every write, on top of the motors' own Min/Max_Position_Limit.

    Attributes:
        port: serial port of the U2D2 (`lerobot-find-port`), e.g. /dev/ttyUSB0.
        motor_model: Dynamixel model of all ten servos (a key of LeRobot's Dynamixel tables).
        max_relative_target: largest change of a joint target per step relative to the measured
            position (rad); None disables the cap.
        disable_torque_on_disconnect: let the fingers go limp on disconnect (else they hold).
        inverted_joints: joints whose motor turns the other way (calibration drive_mode = 1).
    """

    port: str = "/dev/ttyUSB0"
    motor_model: str = "xm430-w350"
    max_relative_target: float | None = 0.5
    disable_torque_on_disconnect: bool = True
    inverted_joints: list[str] = field(default_factory=list)

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.motor_model not in MODEL_NUMBER_TABLE:
            raise ValueError(
                f"motor_model must be one of LeRobot's Dynamixel models {sorted(MODEL_NUMBER_TABLE)}, "
                f"got {self.motor_model!r}"
            )
        if self.max_relative_target is not None and not (
            math.isfinite(self.max_relative_target) and self.max_relative_target > 0
        ):
            raise ValueError(f"max_relative_target must be > 0 rad or None, got {self.max_relative_target}")
        unknown = [j for j in self.inverted_joints if j not in DMANUS_MOTOR_IDS]
        if unknown:
            raise ValueError(f"inverted_joints {unknown} are not D'Manus joints {list(DMANUS_MOTOR_IDS)}")
