"""`--teleop.type=modem_scripted_expert`: a task's scripted expert driving a connected modem robot."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from lerobot.teleoperators.config import TeleoperatorConfig

from lerobot_modem.utils.config_errors import shows_config_errors

# every task's expert runs on modem_sim, which hands it the simulator's state; on a real robot the
# object state is believed (RobotTaskView: a block carried by the gripper), which only bin pick has
SCRIPTED_TASKS = ("planar_push", "incline_push", "bin_pick", "in_hand_reorient")
ROBOT_SCRIPTED_TASKS = ("bin_pick",)


@TeleoperatorConfig.register_subclass("modem_scripted_expert")
@shows_config_errors
@dataclass
class ModemScriptedExpertConfig(TeleoperatorConfig):
    """The paper's hand-coded demos on the robot: the sim expert of the task, fed with the robot's
    measured TCP and the object pose that the scripted reset left it in (real robots: bin_pick),
    or, on `--robot.type=modem_sim`, with the simulator's state (every task).

    Attributes:
        task: task key of the expert (its action space must be the robot's); on a real robot only
            bin_pick, on modem_sim any task.
        robot_id: id of the connected robot to read (None: the only connected modem robot).
        object_position: where the reset placed the object (world frame, m; real robots only:
            modem_sim knows where its object is, and so do object_yaw and goal_position).
        object_yaw: the object's yaw there (rad).
        goal_position: where to bring it (bin pick: 25 cm above the bin).
        noise_std: Gaussian noise on the normalised action (the paper's demos: small).
        seed: seed of that noise; the expert restarts (same seed) every episode.
        episode_steps: actions per episode (= dataset.episode_time_s x dataset.fps); the expert
            restarts after `episode_steps + reset_steps` actions (on modem_sim: at every scene the
            robot draws instead, see its own episode_steps).
        reset_steps: actions of the reset period between episodes (= reset_time_s x fps), during
            which the expert opens and returns to the hover pose above the object.
    """

    task: str = "bin_pick"
    robot_id: str | None = None
    object_position: list[float] = field(default_factory=lambda: [0.5, 0.0, 0.856])
    object_yaw: float = 0.0
    goal_position: list[float] = field(default_factory=lambda: [0.5, 0.0, 1.1])
    noise_std: float = 0.0
    seed: int = 0
    episode_steps: int = 100
    reset_steps: int = 0

    def __post_init__(self) -> None:
        if self.task not in SCRIPTED_TASKS:
            raise ValueError(
                f"task must be one of {SCRIPTED_TASKS} (tasks with a scripted expert; on a real robot "
                f"only {ROBOT_SCRIPTED_TASKS}), got {self.task!r}"
            )
        for name in ("object_position", "goal_position"):
            values = getattr(self, name)
            if len(values) != 3 or not all(math.isfinite(v) for v in values):
                raise ValueError(f"{name} must be 3 finite values (m, world frame), got {values}")
        if not math.isfinite(self.object_yaw):
            raise ValueError(f"object_yaw must be finite (rad), got {self.object_yaw}")
        if not 0.0 <= self.noise_std < 1.0:
            raise ValueError(f"noise_std must be in [0, 1) (normalised units), got {self.noise_std}")
        if self.episode_steps < 1 or self.reset_steps < 0:
            raise ValueError(
                f"episode_steps must be >= 1 and reset_steps >= 0, got {self.episode_steps}, {self.reset_steps}"
            )
