"""Teleoperators (HARDWARE.md): importing this package registers `--teleop.type=modem_scripted_expert`."""

from lerobot_modem.teleoperators.scripted_expert import (
    ModemScriptedExpert,
    ModemScriptedExpertConfig,
    RobotTaskView,
)

__all__ = ["ModemScriptedExpert", "ModemScriptedExpertConfig", "RobotTaskView"]
