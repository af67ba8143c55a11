"""Demonstrations: record scripted-expert episodes into a LeRobotDataset, and load any demo
LeRobotDataset (ours or `lerobot-record`'s) into replay episodes.

Dataset rows follow LeRobot's convention: row t holds o_t, a_t, `next.reward` r_t (the reward
after a_t), `next.done`, `next.success`, plus the step's safety-violation flag.
"""

from __future__ import annotations

from pathlib import Path

import gymnasium as gym
import numpy as np
import torch
from lerobot.utils.constants import ACTION, DONE, OBS_IMAGES, OBS_STATE, REWARD, SUCCESS

from lerobot_modem.online.replay import Episode

SAFETY = "safety_violation"
BRANCH = "policy_branch"
"""Which part of the agent chose the step's action: 0 the BC actor (seeding, `bc`), 1 the BC
branch of the planner, 2 the model branch, 3 a scripted expert (demos)."""
BRANCH_CODES = {"actor": 0, "bc": 1, "model": 2, "expert": 3}


def dataset_features(image_shapes: dict[str, tuple[int, int, int]], state_dim: int, action_dim: int) -> dict:
    """LeRobotDataset features of a MoDem task episode (images stored as PNG in parquet: small
    CPU datasets need no video decoder)."""
    features = {
        key: {"dtype": "image", "shape": shape, "names": ["height", "width", "channels"]}
        for key, shape in image_shapes.items()
    }
    features[OBS_STATE] = {"dtype": "float32", "shape": (state_dim,), "names": None}
    features[ACTION] = {"dtype": "float32", "shape": (action_dim,), "names": None}
    features[REWARD] = {"dtype": "float32", "shape": (1,), "names": None}
    features[DONE] = {"dtype": "bool", "shape": (1,), "names": None}
    features[SUCCESS] = {"dtype": "bool", "shape": (1,), "names": None}
    features[SAFETY] = {"dtype": "bool", "shape": (1,), "names": None}
    features[BRANCH] = {"dtype": "int64", "shape": (1,), "names": None}
    return features


def step_frame(
    images: dict[str, np.ndarray],
    state: np.ndarray,
    action: np.ndarray,
    reward: float,
    done: bool,
    info: dict,
    branch: str,
    task: str,
) -> dict:
    """One dataset row (LeRobot's convention: o_t, a_t, r_t after a_t)."""
    return {
        **images,
        OBS_STATE: np.asarray(state, dtype=np.float32),
        ACTION: np.asarray(action, dtype=np.float32),
        REWARD: np.array([reward], dtype=np.float32),
        DONE: np.array([done]),
        SUCCESS: np.array([bool(info["is_success"])]),
        SAFETY: np.array([bool(info["safety_violation"])]),
        BRANCH: np.array([BRANCH_CODES[branch]], dtype=np.int64),
        "task": task,
    }  # fmt: skip


def observation_images(obs: dict, image_keys: list[str]) -> dict[str, np.ndarray]:
    """Policy image key -> HWC uint8 frame from a gym observation's `pixels` dict."""
    out = {}
    for key in image_keys:
        cam = key.removeprefix(f"{OBS_IMAGES}.")
        if cam not in obs.get("pixels", {}):
            raise ValueError(
                f"observation: the env gives no camera {cam!r} (has {sorted(obs.get('pixels', {}))})"
            )
        out[key] = obs["pixels"][cam]
    return out


def record_expert_demos(
    env: gym.Env,
    expert,
    root: Path,
    repo_id: str,
    image_keys: list[str],
    num_episodes: int,
    seed: int,
    fps: float,
    task_description: str,
) -> Path:
    """Run the scripted expert for `num_episodes` seeded episodes and write them to a
    LeRobotDataset at `root` (only successful episodes are kept, as in the paper)."""
    from lerobot.datasets import LeRobotDataset

    obs, _ = env.reset(seed=seed)
    shapes = {k: v.shape for k, v in observation_images(obs, image_keys).items()}
    features = dataset_features(shapes, obs["agent_pos"].shape[0], env.action_space.shape[0])
    ds = LeRobotDataset.create(
        repo_id=repo_id,
        fps=int(round(fps)),
        features=features,
        root=root,
        use_videos=False,
        robot_type="franka_sim",
    )
    kept, attempt = 0, 0
    while kept < num_episodes:
        if attempt >= 5 * num_episodes:
            raise RuntimeError(
                f"scripted expert: only {kept}/{num_episodes} successful demos in {attempt} tries"
            )
        obs, _ = env.reset(seed=seed + attempt)
        expert.reset(seed + attempt)
        attempt += 1
        frames, done, success = [], False, False
        while not done:
            action = expert.act(env)
            next_obs, reward, terminated, truncated, info = env.step(action)
            done = terminated or truncated
            success = bool(info["is_success"])
            frames.append(
                step_frame(
                    observation_images(obs, image_keys), obs["agent_pos"], action, reward, done, info, "expert",
                    task_description,
                )
            )  # fmt: skip
            obs = next_obs
        if not success:
            continue  # failed demos are excluded (paper)
        for frame in frames:
            ds.add_frame(frame)
        ds.save_episode()
        kept += 1
    ds.finalize()
    return root


def load_demo_episodes(
    repo_id: str, root: str | Path | None, image_keys: list[str], num_episodes: int, first: int = 0
) -> tuple[list[Episode], dict]:
    """Episodes first .. first+num_episodes-1 (uint8 frames) and the stats of a LeRobotDataset,
    offline from `root`. Clear errors for what the world model needs: rewards and every camera
    the policy uses."""
    from lerobot.datasets import LeRobotDataset

    ds = LeRobotDataset(repo_id, root=root, return_uint8=True, video_backend="pyav")
    missing = [k for k in [*image_keys, OBS_STATE, ACTION, REWARD] if k not in ds.meta.features]
    if missing:
        raise ValueError(
            f"demos {repo_id}: missing features {missing} (has {sorted(ds.meta.features)}); MoDem-V2 needs "
            f"the policy's cameras, '{OBS_STATE}', '{ACTION}' and '{REWARD}' (sparse rewards) in the demos"
        )
    if ds.meta.total_episodes < num_episodes:
        raise ValueError(
            f"demos.num_episodes: {num_episodes} requested, {repo_id} has {ds.meta.total_episodes}"
        )
    columns = ds.hf_dataset.with_format(None)
    episode_index = np.asarray(columns["episode_index"])
    episodes = []
    for ep in np.unique(episode_index)[first : first + num_episodes]:
        rows = np.flatnonzero(episode_index == ep)
        items = [ds[int(i)] for i in rows]
        images = {k: np.stack([_hwc_uint8(item[k]) for item in items]) for k in image_keys}
        episodes.append(
            Episode(
                images=images,
                state=np.stack([item[OBS_STATE].numpy() for item in items]).astype(np.float32),
                action=np.stack([item[ACTION].numpy() for item in items]).astype(np.float32),
                reward=np.array([float(item[REWARD]) for item in items], dtype=np.float32),
            )
        )
    return episodes, ds.meta.stats


def _hwc_uint8(image: torch.Tensor) -> np.ndarray:
    x = image if image.dtype == torch.uint8 else (image.clamp(0, 1) * 255).round().to(torch.uint8)
    return x.permute(1, 2, 0).numpy()
