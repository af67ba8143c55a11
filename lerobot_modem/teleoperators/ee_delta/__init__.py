"""`modem_ee_delta`: LeRobot's delta EE teleoperators (gamepad, keyboard_ee) on our EE action."""

from lerobot_modem.teleoperators.ee_delta.config_modem_ee_delta import ModemEEDeltaConfig
from lerobot_modem.teleoperators.ee_delta.modem_ee_delta import ModemEEDelta

__all__ = ["ModemEEDelta", "ModemEEDeltaConfig"]
