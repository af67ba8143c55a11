"""`modem_franka`: the Franka arm through franky-control (docs/hardware.md)."""

from lerobot_modem.robots.franka.config_modem_franka import ModemFrankaConfig
from lerobot_modem.robots.franka.modem_franka import PROPRIOCEPTION_NAMES, ModemFranka

__all__ = ["PROPRIOCEPTION_NAMES", "ModemFranka", "ModemFrankaConfig"]
