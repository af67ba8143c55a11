"""Gymnasium ids `lerobot_modem/<task>-v0` of the task registry (lerobot_modem.tasks), registered
when lerobot_modem.envs is imported."""

from __future__ import annotations

import gymnasium as gym

from lerobot_modem.tasks import TASKS
from lerobot_modem.tasks import task as task_spec

GYM_NAMESPACE = "lerobot_modem"


def gym_id(task: str) -> str:
    """The gymnasium id of a task key, e.g. 'lerobot_modem/planar_push-v0'."""
    return f"{GYM_NAMESPACE}/{task_spec(task).key}-v0"


def register_envs() -> None:
    """Register every task of the registry with gymnasium (idempotent)."""
    for t in TASKS.values():
        env_id = gym_id(t.key)
        if env_id not in gym.registry:
            gym.register(id=env_id, entry_point=t.env_entry_point, max_episode_steps=t.episode_length)
