"""Entry point for LeRobot's plugin auto-discovery (distribution name == this package name)."""

from lerobot_modem import *  # noqa: F401,F403  (importing registers every modem type with LeRobot)
