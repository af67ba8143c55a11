"""SIGKILL in the middle of a run, then `--resume=true`: nothing is lost (real CLI, subprocess)."""

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

pytestmark = pytest.mark.slow
CLI = str(Path(sys.executable).parent / "lerobot-modem-train")


def command(out: Path, total: int, resume: bool = False) -> list[str]:
    return [
        CLI, "--env.type=modem_planar_push", "--env.image_size=32", "--policy.type=modem_v2",
        "--policy.device=cpu", "--policy.push_to_hub=false", "--policy.latent_dim=16", "--policy.mlp_dim=32",
        "--policy.encoder_dim=32", "--policy.num_channels=8", "--policy.num_samples=30", "--policy.num_elites=6",
        "--policy.horizon=3", "--policy.ensemble_size=3", "--policy.seed_steps=100",
        "--policy.agency_ramp_steps=100", "--policy.horizon_ramp_steps=100", "--demos.num_episodes=2",
        "--eval.freq=100", "--eval.episodes=1", f"--output_dir={out}", f"--total_steps={total}",
        "--bc_steps=5", "--initial_fit_updates=4", "--batch_size=8", "--save_freq=100", f"--resume={str(resume).lower()}",
    ]  # fmt: skip


def dataset_episodes(out: Path) -> int:
    info = out / "online_dataset" / "meta" / "info.json"
    return json.loads(info.read_text())["total_episodes"] if info.exists() else 0


def test_sigkill_mid_run_then_resume_loses_nothing(tmp_path):
    out = tmp_path / "run"
    env = {**os.environ, "HF_HUB_OFFLINE": "1", "MUJOCO_GL": "egl"}
    proc = subprocess.Popen(command(out, 2000), env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    deadline = time.monotonic() + 400
    # Kill mid-phase: after the checkpoint at step 200, with at least one episode written after it.
    while time.monotonic() < deadline and proc.poll() is None:
        if (out / "checkpoints" / "000000200").exists() and dataset_episodes(out) >= 6:
            break
        time.sleep(0.2)
    assert proc.poll() is None, proc.stderr.read().decode()[-3000:]
    proc.send_signal(signal.SIGKILL)
    proc.wait()

    from lerobot.datasets import LeRobotDataset

    written = dataset_episodes(out)
    ds = LeRobotDataset("local/modem_planar_push_online", root=out / "online_dataset", video_backend="pyav")
    assert ds.meta.total_episodes == written and len(ds) == 50 * written  # loadable after the kill
    saved = json.loads((out / "checkpoints" / "last" / "training_state" / "run_state.json").read_text())
    assert saved["dataset_episodes"] < written  # episodes reached the dataset after the checkpoint

    # The kill lands between an episode's dataset write and its train-log row: the last episode
    # in the dataset has no row (drop it, if the kill came just after it was written).
    log_file = out / "train_log.csv"
    lines = log_file.read_text().splitlines(keepends=True)
    if int(lines[-1].split(",")[0]) == 50 * written:
        log_file.write_text("".join(lines[:-1]))
    assert int(log_file.read_text().splitlines()[-1].split(",")[0]) < 50 * written

    total = 50 * (written + 2)
    done = subprocess.run(
        command(out, total, resume=True), env=env, capture_output=True, text=True, timeout=600
    )
    assert done.returncode == 0, done.stderr[-3000:]
    final = json.loads((out / "checkpoints" / "last" / "training_state" / "run_state.json").read_text())
    assert final["env_step"] == total and final["episodes"] == written + 2
    assert final["dataset_episodes"] == dataset_episodes(out) == written + 2
    replay = np.load(out / "checkpoints" / "last" / "training_state" / "replay_online.npz")
    assert int(replay["size"]) == total  # every written episode is in the replay, none twice
    import csv

    with log_file.open() as f:
        rows = list(csv.DictReader(f))
    # one row per episode, the recovered ones included, and the violations of every episode counted
    assert [int(r["env_step"]) for r in rows] == list(range(50, total + 1, 50))
    ds = LeRobotDataset("local/modem_planar_push_online", root=out / "online_dataset", video_backend="pyav")
    in_dataset = int(np.asarray(ds.hf_dataset["safety_violation"]).sum())
    assert sum(int(r["violations"]) for r in rows) == final["train_violations"] == in_dataset
