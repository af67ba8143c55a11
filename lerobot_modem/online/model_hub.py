"""Online checkpoints -> a model repo on the hub, in the background (`--checkpoints.push_to_hub`).

Every `--checkpoints.push_every` checkpoints, and at the end, the latest checkpoint's
`pretrained_model` folder (weights, config, processors: what `lerobot-eval --policy.path=<repo>`
and `ModemV2Policy.from_pretrained(<repo>)` load) is pushed with a model card that says what the
policy is: task, method, env steps, the last evaluation's success and safety violations, and the
demos it learned from. The push runs in `HubSync`'s thread with the online dataset's rules: it
never blocks the control loop, a failure is retried with backoff, and the next push carries the
newest checkpoint.

A checkpoint folder is never written again after its atomic rename (engine.save_checkpoint), so
the snapshot links its files instead of copying them.
"""

from __future__ import annotations

import json
import os
import shutil
from collections.abc import Callable
from pathlib import Path

import yaml

CARD_TEMPLATE = """# MoDem-V2 online policy: {task}

A lerobot-modem MoDem-V2 policy (`--policy.type=modem_v2`)
after **{env_step} env steps** of online learning (`lerobot-modem-train`), method `{method}`.

| | |
|---|---|
| task | `{task}` |
| method | `{method}` (ensemble K = {ensemble_size}) |
| env steps | {env_step} ({episodes} episodes, phase `{phase}`) |
| agency alpha | {alpha} |
| last evaluation | {evaluation} |
| safety violations in training | {train_violations} |
| demos | `{demos}` |
| online dataset | `{online_dataset}` |

Load it with `ModemV2Policy.from_pretrained("{repo_id}")` or evaluate it with
`lerobot-eval --policy.path={repo_id} --env.type={env_type}`.
"""


def model_card(repo_id: str, run_config: dict, run_state: dict) -> str:
    """The card of one checkpoint: YAML metadata (LeRobot's library name and tags) + a summary."""
    policy, env, robot = run_config.get("policy") or {}, run_config.get("env"), run_config.get("robot")
    task = env["type"] if env else f"{robot['type']} / {robot.get('task')}" if robot else "unknown"
    evals = run_state.get("evals") or []
    last = evals[-1] if evals else None
    evaluation = (
        f"success {last['success_rate']:.2f} (official criterion {last.get('success_rate_official', float('nan')):.2f}), "
        f"{last['violations_total']} safety violations over its episodes, at env step {last['env_step']}"
        if last
        else "none yet"
    )
    demos = (run_config.get("demos") or {}).get("repo_id") or "scripted-expert demos"
    header = {
        "library_name": "lerobot",
        "pipeline_tag": "robotics",
        "tags": ["lerobot", "robotics", "modem_v2", policy.get("method", "modem_v2")],
    }
    if "/" in demos and not demos.startswith("local/"):
        header["datasets"] = [demos]
    body = CARD_TEMPLATE.format(
        task=task,
        env_type=env["type"] if env else "<your env>",
        method=policy.get("method", "modem_v2"),
        ensemble_size=policy.get("ensemble_size"),
        env_step=run_state.get("env_step", 0),
        episodes=run_state.get("episodes", 0),
        phase=run_state.get("phase"),
        alpha=f"{last['alpha']:.2f}" if last else "-",
        evaluation=evaluation,
        train_violations=run_state.get("train_violations", 0),
        demos=demos,
        online_dataset=(run_config.get("dataset") or {}).get("repo_id") or "local (not pushed)",
        repo_id=repo_id,
    )
    return f"---\n{yaml.safe_dump(header, sort_keys=False)}---\n\n{body}"


def snapshot_checkpoint(output_dir: Path, staging: Path, repo_id: str) -> Path:
    """`checkpoints/last/pretrained_model` + its card in a fresh folder under `staging`."""
    checkpoint = (output_dir / "checkpoints" / "last").resolve()
    model = checkpoint / "pretrained_model"
    if not model.is_dir():
        raise FileNotFoundError(
            f"checkpoints.push_to_hub: no checkpoint to push under {output_dir / 'checkpoints'}"
        )
    shutil.rmtree(staging, ignore_errors=True)  # one push at a time: the last snapshot is done
    folder = Path(staging) / checkpoint.name
    folder.mkdir(parents=True)
    for path in model.iterdir():
        if path.is_file():
            os.link(path, folder / path.name)  # the checkpoint is immutable after its rename
    run_state = json.loads((checkpoint / "training_state" / "run_state.json").read_text())
    run_config = json.loads((output_dir / "run_config.json").read_text())
    (folder / "README.md").write_text(model_card(repo_id, run_config, run_state))
    return folder


def hub_model_push(repo_id: str, private: bool | None) -> Callable[[Path], None]:
    """The real push path: huggingface_hub's create_repo + upload_folder (as LeRobot's
    `PreTrainedPolicy.push_model_to_hub` does)."""

    def push(folder: Path) -> None:
        from huggingface_hub import HfApi

        api = HfApi()
        api.create_repo(repo_id, repo_type="model", private=private, exist_ok=True)
        api.upload_folder(
            repo_id=repo_id,
            repo_type="model",
            folder_path=folder,
            commit_message=f"online checkpoint at env step {int(folder.name)}",
        )

    return push
