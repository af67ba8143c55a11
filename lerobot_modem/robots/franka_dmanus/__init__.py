"""`modem_franka_dmanus`: the Franka arm with the D'Manus hand, one action vector (in-hand task)."""

from lerobot_modem.robots.franka_dmanus.config_modem_franka_dmanus import ModemFrankaDManusConfig
from lerobot_modem.robots.franka_dmanus.modem_franka_dmanus import ModemFrankaDManus

__all__ = ["ModemFrankaDManus", "ModemFrankaDManusConfig"]
