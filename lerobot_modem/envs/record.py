"""`lerobot-modem-record`: scripted-expert demonstrations of a sim task -> a LeRobotDataset (v3).

    lerobot-modem-record --env.type=modem_bin_pick --env.image_size=224 --env.depth=true \\
        --repo_id=local/bin_pick_demos --root=/tmp/bin_pick_demos --num_episodes=10 --seed=0

Writes camera images (PNG in parquet), `observation.state`, `action`, `next.reward`, `next.done`,
`next.success`, the safety flags and `policy_branch` (3 = expert), and the task's dataset card
(lerobot_modem/datasets_cards/<task>/README.md plus a section on this recording) as the dataset's README.md.
Failed expert episodes are not kept (the paper's 10 demos are successful ones).

(No `from __future__ import annotations` here: LeRobot's `parser.wrap` reads the config class
from the real annotation of the wrapped function.)
"""

import logging
import shutil
from dataclasses import dataclass
from pathlib import Path

import gymnasium as gym
from lerobot.configs import parser
from lerobot.envs.configs import EnvConfig
from lerobot.utils.constants import HF_LEROBOT_HOME, OBS_IMAGES
from tqdm import tqdm

from lerobot_modem.datasets import (
    RecordingSummary,
    card_path,
    push_with_card,
    read_recording_summary,
    record,
)
from lerobot_modem.envs.configs import ModemEnvConfig
from lerobot_modem.envs.experts import make_expert
from lerobot_modem.utils.console import exit_on_user_error, quiet_library_noise

log = logging.getLogger(__name__)


@dataclass
class RecordConfig:
    env: EnvConfig | None = None
    """The task, `--env.type=modem_<task>`, and its options (`--env.image_size`, `--env.depth`, ...)."""
    repo_id: str | None = None
    """Dataset id, e.g. local/bin_pick_demos (a hub id such as user/bin_pick_demos to push)."""
    root: str | None = None
    """Dataset folder; default $HF_LEROBOT_HOME/<repo_id>, as LeRobot."""
    num_episodes: int = 10
    """Successful demonstrations to record (the paper uses 10)."""
    seed: int = 0
    """Episode seeds are seed, seed + 1, ... (a failed attempt uses up its seed)."""
    expert_noise_std: float = 0.02
    """Gaussian noise of the scripted expert's actions (normalised units)."""
    resume: bool = False
    """Append num_episodes more to the dataset at root, continuing after its used seeds."""
    overwrite: bool = False
    """Replace an existing dataset at root."""
    push_to_hub: bool = False
    """Push the dataset and its card with LeRobot's push_to_hub when done."""
    private: bool = False
    """Create the hub repository as private."""

    @property
    def dataset_root(self) -> Path:
        return Path(self.root) if self.root else HF_LEROBOT_HOME / self.repo_id

    def validate(self) -> None:
        if self.env is None:
            raise ValueError("env: expected --env.type=modem_<task>, e.g. --env.type=modem_bin_pick")
        if not isinstance(self.env, ModemEnvConfig):
            raise ValueError(
                f"env.type: the recorder has scripted experts for the MoDem tasks only "
                f"(modem_planar_push, modem_incline_push, modem_bin_pick, modem_in_hand_reorient), "
                f"got {self.env.type!r}"
            )
        if self.env.obs_type != "pixels":
            raise ValueError(
                f"env.obs_type: the recorder writes camera datasets, expected 'pixels', got {self.env.obs_type!r}"
            )
        if not self.repo_id or "/" not in self.repo_id:
            raise ValueError(
                f"repo_id: expected <owner>/<name>, e.g. local/bin_pick_demos, got {self.repo_id!r}"
            )
        if self.num_episodes <= 0:
            raise ValueError(f"num_episodes: expected >= 1, got {self.num_episodes}")
        if self.expert_noise_std < 0:
            raise ValueError(f"expert_noise_std: expected >= 0, got {self.expert_noise_std}")
        if self.resume and self.overwrite:
            raise ValueError("resume and overwrite: pick one (append to the dataset, or replace it)")
        if self.push_to_hub and self.repo_id.split("/")[0] == "local":
            raise ValueError(
                f"push_to_hub: repo_id {self.repo_id!r} is a local id; use <hub user or org>/<name>"
            )
        root = self.dataset_root
        is_dataset = (root / "meta" / "info.json").exists()
        if self.resume and not is_dataset:
            raise ValueError(f"resume: no LeRobotDataset at {root} (no meta/info.json) to append to")
        if root.exists() and not self.resume:
            if not self.overwrite:
                raise ValueError(
                    f"root: {root} already exists; pass --resume=true to append episodes to it or "
                    f"--overwrite=true to replace it (or choose another --root)"
                )
            if not is_dataset and any(root.iterdir()):
                raise ValueError(
                    f"overwrite: {root} is not empty and holds no LeRobotDataset (meta/info.json); "
                    f"refusing to delete it"
                )


def recording_card(cfg: RecordConfig, task_key: str, total: RecordingSummary, fps: float) -> str:
    """The task's card plus what this dataset holds and how it was made."""
    card = card_path(task_key).read_text().rstrip("\n")
    env = cfg.env
    cameras = ", ".join(env.cameras) + (" (RGB + depth)" if env.depth else " (RGB)")
    seeds = total.kept_seeds
    return (
        f"{card}\n\n## This recording\n\n"
        f"- Repository id: `{cfg.repo_id}`\n"
        f"- Episodes: {len(seeds)} successful demonstrations out of {total.attempts} scripted-expert "
        f"attempts (expert success {total.success_rate:.2f}); kept seeds: {seeds}\n"
        f"- Cameras: {cameras} at {env.image_size}x{env.image_size} px\n"
        f"- Control rate: {fps:g} Hz; episode length {env.episode_length} steps\n"
        f"- Expert action noise (std, normalised units): {cfg.expert_noise_std:g}\n"
        f"- Safety violations in kept episodes: {total.violations}\n"
        f"- Command: `lerobot-modem-record --env.type={env.type} --env.image_size={env.image_size} "
        f"--env.depth={str(env.depth).lower()} --num_episodes={cfg.num_episodes} --seed={cfg.seed} "
        f"--repo_id={cfg.repo_id}`\n"
    )


def record_dataset(cfg: RecordConfig) -> Path:
    """Record `cfg.num_episodes` successful expert demos and write the card; returns the root."""
    cfg.validate()
    root = cfg.dataset_root
    if cfg.overwrite and root.exists():
        shutil.rmtree(root)
    task_key = cfg.env.env_class.task_key
    card_path(task_key)  # a missing card fails before any recording
    env = gym.make(cfg.env.gym_id, **cfg.env.gym_kwargs)
    image_keys = [v for v in cfg.env.features_map.values() if v.startswith(f"{OBS_IMAGES}.")]
    bar = tqdm(total=cfg.num_episodes, desc=f"{task_key} demos", unit="episode")

    def progress(kept: int, attempts: int) -> None:
        bar.n = kept
        bar.set_postfix(attempts=attempts)
        bar.refresh()

    try:
        summary = record(
            env, make_expert(task_key, noise_std=cfg.expert_noise_std), root, cfg.repo_id, image_keys,
            cfg.num_episodes, cfg.seed, cfg.env.fps, env.unwrapped.task_description, resume=cfg.resume,
            safety_kinds=True, progress=progress,
        )  # fmt: skip
    finally:
        bar.close()
        env.close()
    total = read_recording_summary(root)
    (root / "README.md").write_text(recording_card(cfg, task_key, total, float(cfg.env.fps)))
    log.info(
        "recorded %d demos in %d attempts to %s (%d in the dataset)",
        len(summary.kept_seeds),
        summary.attempts,
        root,
        len(total.kept_seeds),
    )
    if cfg.push_to_hub:
        push_with_card(root, cfg.repo_id, (root / "README.md").read_text(), private=cfg.private)
        log.info("pushed %s to the hub", cfg.repo_id)
    return root


@parser.wrap()
def run(cfg: RecordConfig) -> None:
    root = exit_on_user_error("lerobot-modem-record", record_dataset, cfg)
    total = read_recording_summary(root)
    print(f"dataset {cfg.repo_id} at {root}: {len(total.kept_seeds)} episodes ({total.attempts} attempts)")


def main() -> None:
    logging.basicConfig(level=logging.INFO, format="%(levelname)s %(asctime)s %(name)s: %(message)s")
    quiet_library_noise()
    run()


if __name__ == "__main__":
    main()
