"""`modem_scripted_expert`: the tasks' scripted experts as a LeRobot teleoperator."""

from lerobot_modem.teleoperators.scripted_expert.config_modem_scripted_expert import ModemScriptedExpertConfig
from lerobot_modem.teleoperators.scripted_expert.modem_scripted_expert import (
    ModemScriptedExpert,
    RobotTaskView,
)

__all__ = ["ModemScriptedExpert", "ModemScriptedExpertConfig", "RobotTaskView"]
