"""Teleoperators (docs/hardware.md): importing this package registers `--teleop.type=modem_scripted_expert`
(the tasks' scripted experts on the robot) and `--teleop.type=modem_ee_delta` (LeRobot's gamepad /
keyboard_ee deltas integrated into our absolute EE action).
"""

from lerobot_modem.teleoperators.ee_delta import ModemEEDelta, ModemEEDeltaConfig
from lerobot_modem.teleoperators.scripted_expert import (
    ModemScriptedExpert,
    ModemScriptedExpertConfig,
    RobotTaskView,
)

__all__ = [
    "ModemEEDelta",
    "ModemEEDeltaConfig",
    "ModemScriptedExpert",
    "ModemScriptedExpertConfig",
    "RobotTaskView",
]
