"""Gymnasium ids `lerobot_modem/<task>-v0`, registered when lerobot_modem.envs is imported."""

from __future__ import annotations

import gymnasium as gym

GYM_NAMESPACE = "lerobot_modem"

# task key -> (entry point, episode length in control steps); lengths as docs/tasks.md
ENV_ENTRY_POINTS: dict[str, tuple[str, int]] = {
    "planar_push": ("lerobot_modem.envs.planar_push:PlanarPushEnv", 50),
    "incline_push": ("lerobot_modem.envs.incline_push:InclinePushEnv", 50),
    "bin_pick": ("lerobot_modem.envs.bin_pick:BinPickEnv", 100),
    "in_hand_reorient": ("lerobot_modem.envs.in_hand_reorient:InHandReorientEnv", 150),
}


def gym_id(task: str) -> str:
    """The gymnasium id of a task key, e.g. 'lerobot_modem/planar_push-v0'."""
    if task not in ENV_ENTRY_POINTS:
        raise ValueError(f"unknown task '{task}', expected one of {sorted(ENV_ENTRY_POINTS)}")
    return f"{GYM_NAMESPACE}/{task}-v0"


def register_envs() -> None:
    """Register every task with gymnasium (idempotent)."""
    for task, (entry_point, episode_length) in ENV_ENTRY_POINTS.items():
        env_id = gym_id(task)
        if env_id not in gym.registry:
            gym.register(id=env_id, entry_point=entry_point, max_episode_steps=episode_length)
