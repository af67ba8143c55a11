"""`--robot.type=modem_sim`: a simulated task as a robot (no hardware; tests and dry runs)."""

from __future__ import annotations

from dataclasses import dataclass, field

from lerobot.robots.config import RobotConfig

from lerobot_modem.control.task_spaces import TASK_ACTION_SPACES


@RobotConfig.register_subclass("modem_sim")
@dataclass
class ModemSimConfig(RobotConfig):
    """Attributes:
    task: task key of the simulated scene (planar_push, incline_push, bin_pick, in_hand_reorient).
    cameras: camera names of the scene to observe; empty = the task's default cameras.
    image_size: square image side (px) of every camera.
    depth: also deliver `<camera>_depth` (uint8, linear in metres), as a RealSense would.
    seed: seed of the first reset; every later reset (`home()`) draws the next scene.
    """

    task: str = "planar_push"
    cameras: list[str] = field(default_factory=list)
    image_size: int = 64
    depth: bool = False
    seed: int = 0

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.task not in TASK_ACTION_SPACES:
            raise ValueError(f"task must be one of {sorted(TASK_ACTION_SPACES)}, got {self.task!r}")
        if self.image_size <= 0:
            raise ValueError(f"image_size must be > 0 px, got {self.image_size}")
