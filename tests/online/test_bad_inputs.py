"""Bad input gets one clear line, exit status 2, and leaves nothing that blocks the corrected retry.

Each row of the table runs `lerobot-modem-train` (in process, as the console script does) or
loads a policy the way `lerobot-eval --policy.path` does, with one thing wrong, and checks that the
message names the field and what to do.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np
import pytest

from lerobot_modem.online import cli

BASE = [
    "--env.type=modem_planar_push", "--env.obs_type=state", "--policy.type=modem_v2", "--policy.device=cpu",
    "--policy.push_to_hub=false", "--policy.latent_dim=16", "--policy.mlp_dim=32", "--policy.num_samples=30",
    "--policy.num_elites=6", "--policy.seed_steps=50", "--total_steps=100", "--bc_steps=2",
    "--batch_size=8", "--demos.num_episodes=1", "--eval.episodes=1", "--eval.freq=100",
]  # fmt: skip


def run_main(monkeypatch, capsys, program: str, main, *args: str) -> tuple[int, str]:
    """`program <args>` through its console-script entry point `main`: (exit status, stderr)."""
    monkeypatch.setattr(sys, "argv", [program, *args])
    try:
        main()
        status = 0
    except SystemExit as stop:
        status = stop.code if isinstance(stop.code, int) else 1
    return status, capsys.readouterr().err


def run_train(monkeypatch, capsys, *args: str) -> tuple[int, str]:
    return run_main(monkeypatch, capsys, "lerobot-modem-train", cli.main, *args)


def with_base(out: Path, *overrides: str) -> list[str]:
    """BASE with `overrides` replacing the same fields, and the output folder."""
    names = {o.split("=", 1)[0] for o in overrides}
    return [a for a in BASE if a.split("=", 1)[0] not in names] + [*overrides, f"--output_dir={out}"]


def without_policy(args: list[str]) -> list[str]:
    """The args without --policy.* (a --policy.path brings its own config)."""
    return [a for a in args if not a.startswith("--policy.")]


def tiny_dataset(root: Path, state_dim: int = 6, nan: bool = False, reward: bool = True) -> str:
    """A 1-episode LeRobotDataset with no camera (state, action 3-D, reward), NaN on request."""
    from lerobot.datasets import LeRobotDataset

    features = {
        "observation.state": {"dtype": "float32", "shape": (state_dim,), "names": None},
        "action": {"dtype": "float32", "shape": (3,), "names": None},
    }
    if reward:
        features["next.reward"] = {"dtype": "float32", "shape": (1,), "names": None}
    ds = LeRobotDataset.create(repo_id="local/bad", fps=10, features=features, root=root, use_videos=False)
    for t in range(12):
        state = np.zeros(state_dim, dtype=np.float32)
        if nan and t == 7:
            state[0] = np.nan
        frame = {"observation.state": state, "action": np.zeros(3, dtype=np.float32), "task": "push"}
        if reward:
            frame["next.reward"] = np.array([0.0], dtype=np.float32)
        ds.add_frame(frame)
    ds.save_episode()
    ds.finalize()
    return "local/bad"


def started_run(out: Path) -> None:
    """An output folder of a run that started (it has a train log)."""
    out.mkdir(parents=True)
    (out / "run_config.json").write_text("{}")
    (out / "train_log.csv").write_text("env_step\n50\n")


def not_a_dir(tmp_path: Path) -> Path:
    blocker = tmp_path / "a_file"
    blocker.write_text("not a folder")
    return blocker / "run"


# (id, args after BASE given the tmp folder, what the message must say, a setup of the tmp folder)
CASES = [
    ("no env nor robot", lambda t: ["--policy.type=modem_v2", f"--output_dir={t / 'o'}"],
     "env/robot: expected exactly one of --env.type", None),
    ("env and robot", lambda t: [*with_base(t / "o"), "--robot.type=modem_sim", "--robot.task=planar_push"],
     "env/robot: expected exactly one", None),
    ("demos.root missing", lambda t: with_base(t / "o", "--demos.repo_id=local/x", "--demos.root=/nonexistent"),
     "demos.root: no LeRobot dataset at /nonexistent", None),
    ("demos not a dataset", lambda t: with_base(t / "o", "--demos.repo_id=local/x", f"--demos.root={t}"),
     "demos.root: no LeRobot dataset at", None),
    ("demos offline, no root", lambda t: with_base(t / "o", "--demos.repo_id=nobody/nothing"),
     "demos.root: offline (HF_HUB_OFFLINE=1)", None),
    ("demos without reward", lambda t: with_base(t / "o", "--demos.repo_id=local/bad", f"--demos.root={t / 'ds'}"),
     "missing features ['next.reward']", lambda t: tiny_dataset(t / "ds", reward=False)),
    ("demos with NaN", lambda t: with_base(t / "o", "--demos.repo_id=local/bad", f"--demos.root={t / 'ds'}"),
     "'observation.state' of episode 0 is not finite at step 7", lambda t: tiny_dataset(t / "ds", nan=True)),
    ("demos of another task", lambda t: with_base(t / "o", "--demos.repo_id=local/bad", f"--demos.root={t / 'ds'}"),
     "recorded for another task or robot", lambda t: tiny_dataset(t / "ds")),
    ("too few demo episodes", lambda t: with_base(t / "o", "--demos.repo_id=local/bad", f"--demos.root={t / 'ds'}",
                                                  "--demos.num_episodes=5"),
     "demos.num_episodes: 5 requested, local/bad has 1", lambda t: tiny_dataset(t / "ds")),
    ("total_steps 0", lambda t: with_base(t / "o", "--total_steps=0"), "total_steps: expected > 0", None),
    ("batch_size negative", lambda t: with_base(t / "o", "--batch_size=-4"), "batch_size: expected > 0", None),
    ("utd_ratio 0", lambda t: with_base(t / "o", "--utd_ratio=0"), "utd_ratio: expected > 0", None),
    ("eval.freq 0", lambda t: with_base(t / "o", "--eval.freq=0"), "eval: expected freq > 0", None),
    ("dataset.push_every 0", lambda t: with_base(t / "o", "--dataset.push_every=0"),
     "dataset.push_every: expected > 0", None),
    ("demos.num_episodes 0", lambda t: with_base(t / "o", "--demos.num_episodes=0"),
     "demos.num_episodes: expected > 0", None),
    ("bc_feature_cache", lambda t: with_base(t / "o", "--replay.bc_feature_cache=maybe"),
     "replay.bc_feature_cache: expected auto, on or off", None),
    ("checkpoints without repo", lambda t: with_base(t / "o", "--checkpoints.push_to_hub=true"),
     "checkpoints.repo_id: --checkpoints.push_to_hub=true needs a hub model repo", None),
    ("wandb mode", lambda t: with_base(t / "o", "--wandb.enable=true", "--wandb.mode=sometimes"),
     "wandb.mode: expected online, offline or disabled", None),
    ("torque penalty twice", lambda t: with_base(t / "o", "--env.torque_penalty=0.1", "--policy.torque_penalty=0.1"),
     "torque_penalty: set in both", None),
    ("resume without checkpoint", lambda t: with_base(t / "o", "--resume=true", "--replay.on_disk=true"),
     "resume: no checkpoint under", None),
    ("resume in-memory replay", lambda t: with_base(t / "o", "--resume=true", "--replay.on_disk=false"),
     "resume: needs --replay.on_disk=true", None),
    ("started run, no resume", lambda t: with_base(t / "o"), "exists; pass --resume=true", lambda t: started_run(t / "o")),
    ("output_dir under a file", lambda t: with_base(not_a_dir(t)), "a_file/run", None),
    ("checkpoint of another policy", lambda t: [*without_policy(with_base(t / "o")), f"--policy.path={t / 'tdmpc'}"],
     "policy: expected a modem_v2 policy, got type 'tdmpc'", lambda t: tdmpc_checkpoint(t / "tdmpc")),
]  # fmt: skip


def run_record(monkeypatch, capsys, *args: str) -> tuple[int, str]:
    from lerobot_modem.envs import record

    return run_main(monkeypatch, capsys, "lerobot-modem-record", record.main, *args)


RECORD_CASES = [
    ("no env", lambda t: ["--repo_id=local/x", f"--root={t / 'x'}"], "env: expected --env.type=modem_<task>"),
    ("state obs", lambda t: ["--env.type=modem_planar_push", "--env.obs_type=state", "--repo_id=local/x",
                             f"--root={t / 'x'}"], "env.obs_type: the recorder writes camera datasets"),
    ("bad repo id", lambda t: ["--env.type=modem_planar_push", "--repo_id=noslash", f"--root={t / 'x'}"],
     "repo_id: expected <owner>/<name>"),
    ("zero episodes", lambda t: ["--env.type=modem_planar_push", "--repo_id=local/x", "--num_episodes=0",
                                 f"--root={t / 'x'}"], "num_episodes: expected >= 1"),
    ("existing root", lambda t: ["--env.type=modem_planar_push", "--repo_id=local/x", f"--root={t}"],
     "already exists; pass --resume=true"),
    ("push a local id", lambda t: ["--env.type=modem_planar_push", "--repo_id=local/x", "--push_to_hub=true",
                                   f"--root={t / 'x'}"], "push_to_hub: repo_id 'local/x' is a local id"),
]  # fmt: skip


@pytest.mark.parametrize(("args", "message"), [c[1:] for c in RECORD_CASES], ids=[c[0] for c in RECORD_CASES])
def test_a_bad_recorder_input_is_one_line_naming_the_field(tmp_path, monkeypatch, capsys, args, message):
    monkeypatch.chdir(tmp_path)
    status, err = run_record(monkeypatch, capsys, *args(tmp_path))
    assert status == 2 and "Traceback" not in err, err[-3000:]
    assert any(message in line for line in err.splitlines() if "error:" in line), err[-3000:]


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--robot.type=modem_sim", "--robot.task=stacking"], "invalid ModemSimConfig: task"),
        (
            ["--robot.type=modem_sim", "--robot.task=bin_pick"],
            "demos.repo_id: a robot run learns from recorded demos",
        ),
        (
            ["--robot.type=modem_franka", "--robot.task=bin_pick", "--robot.gripper_force=500"],
            "gripper_force must be in (0, 70] N",
        ),
    ],
    ids=["sim task", "robot run without demos", "franka gripper force"],
)
def test_a_bad_robot_config_names_the_field(tmp_path, monkeypatch, capsys, caplog, args, message):
    """Robot configs refuse bad values in __post_init__, where draccus would hide the message:
    it reaches the user as a logged error line (and the run never connects anything)."""
    monkeypatch.chdir(tmp_path)
    status, err = run_train(monkeypatch, capsys, *without_env(with_base(tmp_path / "o")), *args)
    assert status != 0
    assert message in err + caplog.text, (err + caplog.text)[-3000:]


def without_env(args: list[str]) -> list[str]:
    return [a for a in args if not a.startswith("--env.")]


def tdmpc_checkpoint(folder: Path) -> None:
    from lerobot.policies.tdmpc.configuration_tdmpc import TDMPCConfig

    TDMPCConfig(device="cpu", push_to_hub=False).save_pretrained(folder)


@pytest.mark.parametrize(("args", "message", "setup"), [c[1:] for c in CASES], ids=[c[0] for c in CASES])
def test_a_bad_input_is_one_line_naming_the_field(tmp_path, monkeypatch, capsys, args, message, setup):
    monkeypatch.chdir(tmp_path)  # nothing lands in the checkout, whatever the case writes
    if setup is not None:
        setup(tmp_path)
    status, err = run_train(monkeypatch, capsys, *args(tmp_path))
    assert status == 2, err[-2000:]
    assert "Traceback" not in err, err[-3000:]
    errors = [line for line in err.splitlines() if "error:" in line or line.startswith("ERROR")]
    assert any(message in line for line in errors), err[-3000:]


def test_a_failed_start_does_not_block_the_corrected_retry(tmp_path, monkeypatch, capsys):
    out = tmp_path / "run"
    status, err = run_train(
        monkeypatch, capsys, *with_base(out, "--demos.repo_id=local/x", "--demos.root=/nowhere")
    )
    assert status == 2 and (out / "run_config.json").exists()
    status, err = run_train(monkeypatch, capsys, *with_base(out))
    assert status == 0, err[-3000:]
    assert json.loads((out / "eval_log.json").read_text())[-1]["env_step"] == 100


def test_a_truncated_checkpoint_names_the_file_and_what_to_do(tmp_path):
    """What lerobot-eval --policy.path=<folder> and the engine's --policy.path load."""
    import torch

    from lerobot_modem.policy import ModemV2Policy
    from tests.policy.conftest import tiny_config

    torch.manual_seed(0)
    ModemV2Policy(tiny_config()).save_pretrained(tmp_path)
    weights = tmp_path / "model.safetensors"
    weights.write_bytes(weights.read_bytes()[:1000])
    with pytest.raises(
        ValueError, match=r"policy.path: the weights in .* cannot be read .*truncated or corrupt"
    ):
        ModemV2Policy.from_pretrained(tmp_path)
