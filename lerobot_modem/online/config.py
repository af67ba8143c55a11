"""Configuration of an online MoDem-V2 run (`lerobot-modem-train`), one object for the run.

Policy hyperparameters live in the policy config (`--policy.*`, or `--policy.path=<checkpoint>`
from `lerobot-train`); this object holds what belongs to the run: the env, the demos, the phases'
lengths, the replay, evaluation, checkpoints and logging.
"""

from __future__ import annotations

import datetime as dt
from dataclasses import dataclass, field
from pathlib import Path

from lerobot.configs import parser
from lerobot.configs.policies import PreTrainedConfig
from lerobot.envs.configs import EnvConfig


@dataclass
class ReplayConfig:
    capacity: int | None = None
    """Online replay capacity in steps; None = total_steps (the run never overwrites data)."""
    on_disk: bool = True
    """Keep frames in memory-mapped files under the run directory (only touched pages in RAM)."""
    per_alpha: float = 0.6
    per_beta: float = 0.4


@dataclass
class DemoConfig:
    repo_id: str | None = None
    """LeRobotDataset of demonstrations (as written by lerobot-record or our recorder)."""
    root: str | None = None
    """Local folder of that dataset (offline use)."""
    num_episodes: int = 10
    """Demos to use; with no repo_id, this many scripted-expert episodes are recorded first."""
    fraction_start: float = 0.75
    fraction_end: float = 0.25
    fraction_steps: int = 50_000
    """Demo share of each batch: fraction_start -> fraction_end linearly over this many env steps."""


@dataclass
class EvalConfig:
    freq: int = 2500
    """Evaluate every this many env steps (and at the start and the end)."""
    episodes: int = 30
    seed: int = 10_000
    """Evaluation episodes use seeds seed, seed+1, ... (the same every round)."""


@dataclass
class OnlineDatasetConfig:
    """Where online episodes go: a LeRobotDataset, written as each episode ends."""

    repo_id: str | None = None
    """Default: local/<env type>_online (set a hub id, e.g. user/planar_push_online, to push)."""
    root: str | None = None
    """Default: <output_dir>/online_dataset."""
    push_to_hub: bool = False
    push_every: int = 10
    """Push (in the background, with retries) every this many episodes, and at the end."""
    private: bool | None = None


@dataclass
class OnlineConfig:
    env: EnvConfig | None = None
    policy: PreTrainedConfig | None = None
    demos: DemoConfig = field(default_factory=DemoConfig)
    replay: ReplayConfig = field(default_factory=ReplayConfig)
    eval: EvalConfig = field(default_factory=EvalConfig)
    dataset: OnlineDatasetConfig = field(default_factory=OnlineDatasetConfig)
    output_dir: Path | None = None
    seed: int = 1
    total_steps: int = 200_000
    """Env steps of the whole run, seeding included."""
    bc_steps: int | None = None
    """BC gradient steps when no BC checkpoint is given; None = 2 x demos x episode length."""
    initial_fit_updates: int | None = None
    """Model updates on frozen BC features after seeding; None = seed_steps (official)."""
    batch_size: int = 256
    save_freq: int = 2500
    """Checkpoint every this many env steps (at episode ends)."""
    resume: bool = False
    wandb_enable: bool = False
    wandb_project: str = "lerobot-modem"

    def __post_init__(self) -> None:
        policy_path = parser.get_path_arg("policy")
        if policy_path:
            overrides = parser.get_cli_overrides("policy") or []
            self.policy = PreTrainedConfig.from_pretrained(policy_path, cli_overrides=overrides)
            self.policy.pretrained_path = Path(policy_path)
        if self.output_dir is None:
            stamp = dt.datetime.now().strftime("%Y-%m-%d/%H-%M-%S")
            name = self.env.type if self.env is not None else "run"
            self.output_dir = Path("outputs/modem_online") / stamp / name
        self.output_dir = Path(self.output_dir)

    def validate(self) -> None:
        if self.env is None:
            raise ValueError("env: expected --env.type=<task>, e.g. --env.type=modem_planar_push")
        if self.policy is None:
            raise ValueError("policy: expected --policy.type=modem_v2 or --policy.path=<BC checkpoint>")
        if self.policy.type != "modem_v2":
            raise ValueError(f"policy: expected a modem_v2 policy, got type {self.policy.type!r}")
        for name in ("total_steps", "batch_size", "save_freq"):
            if getattr(self, name) <= 0:
                raise ValueError(f"{name}: expected > 0, got {getattr(self, name)}")
        if self.eval.freq <= 0 or self.eval.episodes <= 0:
            raise ValueError("eval: expected freq > 0 and episodes > 0")
        if self.dataset.push_every <= 0:
            raise ValueError(f"dataset.push_every: expected > 0 episodes, got {self.dataset.push_every}")
        if self.demos.num_episodes <= 0:
            raise ValueError(f"demos.num_episodes: expected > 0, got {self.demos.num_episodes}")

    @classmethod
    def __get_path_fields__(cls) -> list[str]:
        return ["policy"]
