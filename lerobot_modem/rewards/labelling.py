"""Add the sparse reward to demos recorded with `lerobot-record` (which records none).

LeRobot's record loop stores observations and actions only, and two of our rewards are only known
after an episode anyway (bin pick: the drop test; in-hand: the depth test), so rewards are
labelled afterwards, episode by episode, with the task's rule:

- planar/incline push: the LUV colour detector on every frame of the configured camera;
- bin pick: back-filled from the recorded TCP height (`tcp.z` in `observation.state`) and the
  episode's success verdict;
- in-hand: back-filled from the TCP height, the three MCP joints (`tf_mcp.pos`, `ff_mcp.pos`,
  `pf_mcp.pos`) and the success verdict.

The result is a copy of the dataset with `next.reward` (float32) and `next.done` (bool, the
episode's last frame) next to the recorded features, the keys MoDem-V2's training reads.

    python -m lerobot_modem.rewards.labelling --repo_id=local/pick_demos --root=data/pick_demos \\
        --output_dir=data/pick_demos_labelled --task=bin_pick --success="[true, true, false]"
"""

from __future__ import annotations

import logging
from dataclasses import dataclass, field
from pathlib import Path

import draccus
import numpy as np
from lerobot.datasets.dataset_tools import add_features
from lerobot.datasets.lerobot_dataset import LeRobotDataset
from lerobot.utils.constants import OBS_STATE, REWARD

from lerobot_modem.rewards.backfill import (
    LOW_HEIGHT_M,
    backfill_in_hand_rewards,
    backfill_pick_rewards,
    heights_above_table,
    mcp_joints_open,
)
from lerobot_modem.rewards.colour import LuvColourDetector, push_rewards
from lerobot_modem.rewards.masks import rectangle_mask

DONE = "next.done"
BACKFILLED_TASKS = ("bin_pick", "in_hand_reorient")
COLOUR_TASKS = ("planar_push", "incline_push")
MCP_NAMES = ("tf_mcp.pos", "ff_mcp.pos", "pf_mcp.pos")


@dataclass
class LabelConfig:
    """Attributes:
    repo_id: the recorded dataset's repo id.
    root: its local folder (lerobot-record's --dataset.root).
    output_dir: folder of the labelled copy.
    output_repo_id: repo id of the copy (default: `<repo_id>_labelled`).
    task: task key (decides the rule).
    success: per-episode verdict of the post-episode check (bin pick, in-hand), in episode order.
    table_z: table-top height in the world frame (m), sim and real: 0.824.
    low_height: below this height above the table the hand counts as "down" (m).
    mcp_open_below: MCP flexion (rad) under which a finger counts as open (in-hand).
    camera: camera whose frames the colour detector reads (push tasks).
    mask: [top, bottom, left, right] pixel window of the goal in that camera (push tasks).
    target_uv: LUV chroma direction of the object colour (push tasks).
    max_angle: largest hue angle (rad) still counted as the object's colour (push tasks).
    min_solved_steps: solved frames that make a push episode a success (official: 5).
    """

    repo_id: str
    root: str
    output_dir: str
    output_repo_id: str | None = None
    task: str = "bin_pick"
    success: list[bool] = field(default_factory=list)
    table_z: float = 0.824
    low_height: float = LOW_HEIGHT_M
    mcp_open_below: float = 0.6
    camera: str | None = None
    mask: list[int] = field(default_factory=list)
    target_uv: list[float] = field(default_factory=list)
    max_angle: float = 0.35
    min_solved_steps: int = 5


def _state_columns(dataset: LeRobotDataset, names: tuple[str, ...]) -> np.ndarray:
    state_names = list(dataset.meta.features[OBS_STATE]["names"])
    missing = [n for n in names if n not in state_names]
    if missing:
        raise ValueError(
            f"observation.state of {dataset.repo_id} has no {missing} (it has {state_names}); "
            "was it recorded with a modem robot?"
        )
    state = np.stack(dataset.hf_dataset.with_format("numpy")[OBS_STATE])
    return state[:, [state_names.index(n) for n in names]]


def episode_rewards(dataset: LeRobotDataset, cfg: LabelConfig) -> list[np.ndarray]:
    """Rewards of every episode, in episode order (each (T,) float32)."""
    episodes = np.asarray(dataset.hf_dataset.with_format("numpy")["episode_index"])
    order = list(dict.fromkeys(episodes.tolist()))
    if cfg.task in BACKFILLED_TASKS:
        if len(cfg.success) != len(order):
            raise ValueError(
                f"success must give one verdict per episode ({len(order)} episodes in {dataset.repo_id}), "
                f"got {len(cfg.success)}"
            )
        heights = heights_above_table(_state_columns(dataset, ("tcp.z",))[:, 0], cfg.table_z)
        mcp = _state_columns(dataset, MCP_NAMES) if cfg.task == "in_hand_reorient" else None
        rewards = []
        for episode, success in zip(order, cfg.success, strict=True):
            rows = episodes == episode
            if mcp is None:
                rewards.append(backfill_pick_rewards(heights[rows], success, cfg.low_height))
            else:
                mcp_open = mcp_joints_open(mcp[rows], cfg.mcp_open_below)
                rewards.append(backfill_in_hand_rewards(heights[rows], mcp_open, success, cfg.low_height))
        return rewards
    if cfg.task in COLOUR_TASKS:
        key = f"observation.images.{cfg.camera}"
        if key not in dataset.meta.features:
            raise ValueError(
                f"camera must name a recorded camera ({dataset.meta.camera_keys}), got {cfg.camera!r}"
            )
        if len(cfg.mask) != 4 or len(cfg.target_uv) != 2:
            raise ValueError(
                f"mask must be [top, bottom, left, right] and target_uv [u, v], got {cfg.mask} and {cfg.target_uv}"
            )
        height, width = dataset.meta.features[key]["shape"][:2]
        mask = rectangle_mask((height, width), *cfg.mask)
        detector = LuvColourDetector(target_uv=tuple(cfg.target_uv), max_angle=cfg.max_angle)
        rewards = []
        for episode in order:
            indices = np.flatnonzero(episodes == episode)
            frames = np.stack([dataset[int(i)][key].permute(1, 2, 0).numpy() for i in indices])
            rewards.append(push_rewards(frames, mask, detector, cfg.min_solved_steps)[0])
        return rewards
    raise ValueError(f"task must be one of {BACKFILLED_TASKS + COLOUR_TASKS}, got {cfg.task!r}")


def label_dataset(cfg: LabelConfig) -> LeRobotDataset:
    """Write the labelled copy and return it (loaded from `output_dir`)."""
    dataset = LeRobotDataset(cfg.repo_id, root=cfg.root)
    for key in (REWARD, DONE):
        if key in dataset.meta.features:
            raise ValueError(f"{cfg.repo_id} already has '{key}'; label the dataset lerobot-record wrote")
    rewards = episode_rewards(dataset, cfg)
    done = [np.arange(len(r)) == len(r) - 1 for r in rewards]
    labelled = add_features(
        dataset,
        {
            REWARD: (
                np.concatenate(rewards).astype(np.float32)[:, None],
                {"dtype": "float32", "shape": [1], "names": None},
            ),
            DONE: (np.concatenate(done)[:, None], {"dtype": "bool", "shape": [1], "names": None}),
        },
        output_dir=Path(cfg.output_dir),
        repo_id=cfg.output_repo_id or f"{cfg.repo_id}_labelled",
    )
    logging.info("labelled %d episodes of %s into %s", len(rewards), cfg.repo_id, cfg.output_dir)
    return labelled


@draccus.wrap()
def main(cfg: LabelConfig) -> None:
    logging.basicConfig(level=logging.INFO)
    label_dataset(cfg)


if __name__ == "__main__":
    main()
