"""wandb logging of an online run, as `lerobot-train --wandb.enable=true` logs: LeRobot's own
`WandBLogger` (project, run name, the run's config, tags policy/seed/dataset/env, `train/*` and
`eval/*` keys at the env step, checkpoints as model artifacts unless `--wandb.disable_artifact`).

`WandBLogger` reads a handful of `TrainPipelineConfig` fields; `wandb_logger` hands it a view of
the `OnlineConfig` with those fields, so the logger itself is LeRobot's, unchanged. Offline
(`--wandb.mode=offline` or `WANDB_MODE=offline`) it writes the run under `<output_dir>/wandb`
for `wandb sync` later.
"""

from __future__ import annotations

import logging
from pathlib import Path
from types import SimpleNamespace
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from lerobot.common.wandb_utils import WandBLogger

    from lerobot_modem.online.config import OnlineConfig

log = logging.getLogger(__name__)


def job_name(cfg: OnlineConfig) -> str:
    """`--job_name`, else `<method>_<task>` (e.g. modem_v2_modem_planar_push)."""
    if cfg.job_name:
        return cfg.job_name
    task = cfg.env.type if cfg.env is not None else f"{cfg.robot.type}_{cfg.robot.task}"
    return f"{cfg.policy.method}_{task}"


def wandb_logger(cfg: OnlineConfig, config_dict: dict) -> WandBLogger | None:
    """LeRobot's WandBLogger for this run, or None with `--wandb.enable=false`."""
    if not cfg.wandb.enable:
        return None
    from lerobot.common.wandb_utils import WandBLogger

    demos = cfg.demos.repo_id or f"scripted_expert_{cfg.demos.num_episodes}_demos"
    view = SimpleNamespace(
        wandb=cfg.wandb,
        output_dir=cfg.output_dir,
        job_name=job_name(cfg),
        env=cfg.env,
        resume=cfg.resume,
        seed=cfg.seed,
        policy=cfg.policy,
        dataset=SimpleNamespace(repo_id=demos),
        is_reward_model_training=False,
        to_dict=lambda: config_dict,
    )
    return WandBLogger(view)


def scalars(row: dict) -> dict:
    """The numeric and string entries of a log row (what WandBLogger logs; bools as 0/1)."""
    out = {}
    for key, value in row.items():
        if isinstance(value, bool):
            out[key] = int(value)
        elif isinstance(value, int | float | str):
            out[key] = value
    return out


def log_checkpoint(logger: WandBLogger | None, cfg: OnlineConfig, checkpoint: Path) -> None:
    if logger is None or cfg.wandb.disable_artifact:
        return
    try:
        logger.log_policy(checkpoint)
    except Exception as error:  # never stop training (or a robot) for a logging failure
        log.warning("wandb: the checkpoint artifact %s was not logged: %s", checkpoint.name, error)


def finish() -> None:
    """Close the wandb run (a no-op when none is open), also after an error."""
    import wandb

    wandb.finish()
