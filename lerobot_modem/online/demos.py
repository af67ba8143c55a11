"""Demonstrations: load any demo LeRobotDataset (ours or `lerobot-record`'s) into replay episodes.

The dataset format itself (features, rows, scripted-expert recording) lives one layer down in
`lerobot_modem.datasets`, so envs/ can record without importing online/.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch
from lerobot.utils.constants import ACTION, HF_LEROBOT_HOME, OBS_ENV_STATE, OBS_STATE, REWARD, SUCCESS

from lerobot_modem.control.depth import depth_to_uint8
from lerobot_modem.online.replay import Episode


def load_demo_episodes(
    repo_id: str, root: str | Path | None, image_keys: list[str], num_episodes: int, first: int = 0
) -> tuple[list[Episode], dict]:
    """Episodes first .. first+num_episodes-1 (uint8 frames) and the stats of a LeRobotDataset,
    offline from `root`. Clear errors for what the world model needs: rewards and every camera
    the policy uses."""
    ds = open_episode_dataset(repo_id, root, image_keys)
    return read_episodes(ds, image_keys, num_episodes, first), ds.meta.stats


def open_episode_dataset(repo_id: str, root: str | Path | None, image_keys: list[str]):
    """The LeRobotDataset (uint8 frames, depth in metres), checked for the features the world
    model needs."""
    from huggingface_hub import constants
    from lerobot.datasets import LeRobotDataset

    if root is not None and not (Path(root) / "meta" / "info.json").is_file():
        raise FileNotFoundError(
            f"demos.root: no LeRobot dataset at {root} (no meta/info.json); pass the folder that "
            "lerobot-record / lerobot-modem-record wrote, or leave out --demos.repo_id to record "
            "scripted-expert demos (simulated tasks)"
        )
    if (
        root is None
        and constants.HF_HUB_OFFLINE
        and not (HF_LEROBOT_HOME / repo_id / "meta" / "info.json").is_file()
    ):
        raise FileNotFoundError(
            f"demos.root: offline (HF_HUB_OFFLINE=1), and {repo_id} is not under {HF_LEROBOT_HOME}; "
            "pass --demos.root=<the dataset folder>"
        )
    ds = LeRobotDataset(repo_id, root=root, return_uint8=True, video_backend="pyav", depth_output_unit="m")
    missing = [k for k in [*image_keys, OBS_STATE, ACTION, REWARD] if k not in ds.meta.features]
    if missing:
        raise ValueError(
            f"demos {repo_id}: missing features {missing} (has {sorted(ds.meta.features)}); MoDem-V2 needs "
            f"the policy's cameras, '{OBS_STATE}', '{ACTION}' and '{REWARD}' (sparse rewards) in the demos"
        )
    return ds


def read_episodes(ds, image_keys: list[str], num_episodes: int, first: int = 0) -> list[Episode]:
    """Episodes first .. first+num_episodes-1 of an `open_episode_dataset`, refusing non-finite
    values. An episode's success is its last frame's `next.success` where the dataset records
    one (our online datasets do); a dataset without it is taken as demonstrations: successes."""
    repo_id = ds.repo_id
    if ds.meta.total_episodes < first + num_episodes:
        raise ValueError(
            f"demos.num_episodes: {num_episodes} requested, {repo_id} has {ds.meta.total_episodes}"
            + (f" (from episode {first} on)" if first else "")
        )
    columns = ds.hf_dataset.with_format(None)
    episode_index = np.asarray(columns["episode_index"])
    solved = (
        np.asarray(columns[SUCCESS]).reshape(len(episode_index), -1)[:, 0]
        if SUCCESS in ds.meta.features
        else None
    )
    episodes = []
    for ep in np.unique(episode_index)[first : first + num_episodes]:
        rows = np.flatnonzero(episode_index == ep)
        items = [ds[int(i)] for i in rows]
        images = {
            k: np.stack([_hwc_uint8(item[k], k in ds.meta.depth_keys) for item in items]) for k in image_keys
        }
        env_state = None
        if OBS_ENV_STATE in ds.meta.features:
            env_state = np.stack([item[OBS_ENV_STATE].numpy() for item in items]).astype(np.float32)
        episode = Episode(
            images=images,
            state=np.stack([item[OBS_STATE].numpy() for item in items]).astype(np.float32),
            action=np.stack([item[ACTION].numpy() for item in items]).astype(np.float32),
            reward=np.array([float(item[REWARD]) for item in items], dtype=np.float32),
            env_state=env_state,
            success=True if solved is None else bool(solved[rows[-1]]),
        )
        arrays = {
            OBS_STATE: episode.state,
            ACTION: episode.action,
            REWARD: episode.reward,
            OBS_ENV_STATE: env_state,
        }
        for key, values in arrays.items():
            if values is not None and not np.isfinite(values).all():
                step = int(np.flatnonzero(~np.isfinite(values).reshape(len(values), -1).all(1))[0])
                raise ValueError(
                    f"demos {repo_id}: '{key}' of episode {int(ep)} is not finite at step {step} (NaN or inf); "
                    "fix or drop that episode (the world model and the BC loss would train on it)"
                )
        episodes.append(episode)
    return episodes


def _hwc_uint8(image: torch.Tensor, depth: bool = False) -> np.ndarray:
    if depth:  # a depth map (read in metres) -> the envs' uint8 depth encoding (exact for our datasets)
        return depth_to_uint8(image.permute(1, 2, 0).numpy())
    x = image if image.dtype == torch.uint8 else (image.clamp(0, 1) * 255).round().to(torch.uint8)
    return x.permute(1, 2, 0).numpy()
