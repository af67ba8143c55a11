"""`modem_sim`: one of the simulated tasks behind LeRobot's `Robot` interface.

It lets everything that drives a real robot (the online engine's `--robot.type` path with its
12.5 Hz loop and deadlines, `lerobot-record`, teleoperators) run without hardware.
"""

from lerobot_modem.robots.sim.config_modem_sim import ModemSimConfig
from lerobot_modem.robots.sim.modem_sim import ModemSim

__all__ = ["ModemSim", "ModemSimConfig"]
