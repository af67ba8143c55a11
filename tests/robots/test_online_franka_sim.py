"""The online engine on the Franka through the real franky driver against franka-sim: demos from
the simulated bin pick, then BC -> seeding at 12.5 Hz -> initial fit -> online planning on the
"robot", with per-step deadlines reported and every fault counted (issue 5, acceptance 5)."""

from __future__ import annotations

import csv
import json
import time

import gymnasium as gym
import numpy as np
import pytest
from lerobot.datasets import LeRobotDataset

from lerobot_modem.datasets import record
from lerobot_modem.envs.experts import make_expert
from lerobot_modem.online.config import ControlConfig, DemoConfig, EvalConfig, OnlineConfig, RobotRewardConfig
from lerobot_modem.online.engine import train
from lerobot_modem.robots import ModemFranka
from tests.online.helpers import tiny_online_policy
from tests.robots.config_fake_camera import FakeCameraConfig
from tests.robots.conftest import sim_franka_config

pytestmark = pytest.mark.slow
KEYS = ["observation.images.left", "observation.images.right"]


def test_online_engine_runs_a_session_on_the_simulated_franka(franka_sim_host, tmp_path, monkeypatch):
    demos = tmp_path / "demos"
    env = gym.make("lerobot_modem/bin_pick-v0", image_size=32)
    record(env, make_expert("bin_pick"), demos, "local/pick_demos", KEYS, 2, seed=1, fps=12.5,
           task_description=env.unwrapped.task_description)  # fmt: skip
    env.close()

    sends: list[float] = []
    send = ModemFranka.send_action

    def timed_send(robot, action):
        sends.append(time.perf_counter())
        return send(robot, action)

    monkeypatch.setattr(ModemFranka, "send_action", timed_send)
    cameras = {cam: FakeCameraConfig(width=32, height=32, fps=30) for cam in ("left", "right")}
    out = tmp_path / "run"
    result = train(
        OnlineConfig(
            robot=sim_franka_config(franka_sim_host, tmp_path / "calibration", cameras=cameras),
            control=ControlConfig(episode_length=40),
            reward=RobotRewardConfig(source="none"),  # bin pick is labelled after the episode
            policy=tiny_online_policy(seed_steps=40),
            demos=DemoConfig(repo_id="local/pick_demos", root=str(demos), num_episodes=2),
            eval=EvalConfig(freq=1000, episodes=1),
            output_dir=out,
            total_steps=80,
            bc_steps=5,
            initial_fit_updates=4,
            batch_size=8,
            save_freq=40,
        )  # fmt: skip
    )
    with (out / "train_log.csv").open() as f:
        rows = list(csv.DictReader(f))
    assert [r["phase"] for r in rows] == ["online", "online"] and result["state"].env_step == 80
    assert [int(r["updates"]) for r in rows] == [5 + 4, 5 + 4 + 40]
    # every control step went to the driver, paced at 12.5 Hz: 2 training + 2 evaluation episodes
    assert len(sends) == 4 * 40
    gaps = np.diff(sends)
    assert np.median(gaps) == pytest.approx(0.08, abs=0.01)
    for row in rows:  # lateness and faults are reported, whatever this machine's load made of them
        assert int(row["deadline_misses"]) >= 0 and int(row["violations"]) >= 0
        assert float(row["episode_seconds"]) >= 40 * 0.08 - 0.05
    evals = json.loads((out / "eval_log.json").read_text())
    assert [e["env_step"] for e in evals] == [0, 80] and evals[-1]["planner"] == "plan"
    ds = LeRobotDataset(
        "local/modem_franka_bin_pick_online", root=out / "online_dataset", video_backend="pyav"
    )
    assert ds.meta.total_episodes == 2 and ds.meta.robot_type == "modem_franka" and len(ds) == 80
