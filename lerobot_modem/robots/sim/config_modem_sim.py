"""`--robot.type=modem_sim`: a simulated task as a robot (no hardware; tests and dry runs)."""

from __future__ import annotations

from dataclasses import dataclass, field

from lerobot.robots.config import RobotConfig

from lerobot_modem.control.task_spaces import TASK_ACTION_SPACES
from lerobot_modem.utils.config_errors import shows_config_errors


@RobotConfig.register_subclass("modem_sim")
@shows_config_errors
@dataclass
class ModemSimConfig(RobotConfig):
    """Attributes:
    task: task key of the simulated scene (planar_push, incline_push, bin_pick, in_hand_reorient).
    cameras: camera names of the scene to observe; empty = the task's default cameras.
    image_size: square image side (px) of every camera.
    depth: also deliver `<camera>_depth` (uint8, linear in metres), as a RealSense would.
    seed: seed of the first reset; every later reset (`home()`) draws the next scene.
    episode_steps: observations per recorded episode (= lerobot-record's dataset.episode_time_s x
        fps); with it the robot draws the next scene (`home()`) every `episode_steps + reset_steps`
        observations, the scripted reset between episodes. None: only on connect (`home()`).
    reset_steps: observations of lerobot-record's reset period (= dataset.reset_time_s x fps).
    """

    task: str = "planar_push"
    cameras: list[str] = field(default_factory=list)
    image_size: int = 64
    depth: bool = False
    seed: int = 0
    episode_steps: int | None = None
    reset_steps: int = 0

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.task not in TASK_ACTION_SPACES:
            raise ValueError(f"task must be one of {sorted(TASK_ACTION_SPACES)}, got {self.task!r}")
        if self.image_size <= 0:
            raise ValueError(f"image_size must be > 0 px, got {self.image_size}")
        if (self.episode_steps is not None and self.episode_steps < 1) or self.reset_steps < 0:
            raise ValueError(
                f"episode_steps must be >= 1 (or None) and reset_steps >= 0, got {self.episode_steps}, {self.reset_steps}"
            )
