"""The task registry: what the simulated envs, the robots and the online engine all know about a
task, in one place (docs/tasks.md describes each task).

A task has an action space (the normalised absolute end-effector targets, `control.task_spaces`),
the cameras its scripts use, an episode length in control steps, a text description and the sim
env class that simulates it; every task runs at one control rate, 12.5 Hz (80 ms), as the
official envs (2 ms x 40 physics substeps) and the official real-robot loop.
"""

from __future__ import annotations

from dataclasses import dataclass

from lerobot_modem.control.task_spaces import TASK_ACTION_SPACES, ActionSpaceSpec

CONTROL_HZ = 12.5
CONTROL_PERIOD_S = 1.0 / CONTROL_HZ


@dataclass(frozen=True)
class Task:
    key: str
    env_entry_point: str
    """The simulated env class, `module:Class` (gymnasium's entry point)."""
    episode_length: int
    """Control steps per episode."""
    cameras: tuple[str, ...]
    """The cameras the task's scripts use (the sim envs' and modem_sim's defaults)."""
    description: str

    @property
    def action_space(self) -> ActionSpaceSpec:
        return TASK_ACTION_SPACES[self.key]


TASKS: dict[str, Task] = {
    t.key: t
    for t in (
        Task(
            "planar_push", "lerobot_modem.envs.planar_push:PlanarPushEnv", 50, ("right",),
            "Push the red block across the table to the goal position.",
        ),
        Task(
            "incline_push", "lerobot_modem.envs.incline_push:InclinePushEnv", 50, ("top",),
            "Push the yellow capsule up the incline to the top of the bin.",
        ),
        Task(
            "bin_pick", "lerobot_modem.envs.bin_pick:BinPickEnv", 100, ("left", "right"),
            "Pick the red block out of the bin and lift it high above the bin.",
        ),
        Task(
            "in_hand_reorient", "lerobot_modem.envs.in_hand_reorient:InHandReorientEnv", 150, ("left", "right"),
            "Stand the bottle upright in the bin, then open the hand and lift it clear.",
        ),
    )
}  # fmt: skip


def task(key: str) -> Task:
    """The task of a key, or ValueError listing the known keys."""
    try:
        return TASKS[key]
    except KeyError:
        raise ValueError(f"unknown task '{key}', expected one of {sorted(TASKS)}") from None
