"""`modem_dmanus`: the 10-DoF D'Manus hand on a Dynamixel bus (docs/hardware.md)."""

from lerobot_modem.robots.dmanus.config_modem_dmanus import DMANUS_MOTOR_IDS, ModemDManusConfig
from lerobot_modem.robots.dmanus.modem_dmanus import ModemDManus, counts_to_rad, rad_to_counts

__all__ = ["DMANUS_MOTOR_IDS", "ModemDManus", "ModemDManusConfig", "counts_to_rad", "rad_to_counts"]
