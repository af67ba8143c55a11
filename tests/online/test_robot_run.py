"""The online engine driving a LeRobot `Robot` (`--robot.type`): modem_sim, the simulated planar
push behind the robot interface, so the real-robot path (fixed 12.5 Hz loop, per-step deadline,
safe stop on error, checks before anything moves) runs without hardware."""

import csv
import json
import time

import gymnasium as gym
import numpy as np
import pytest
from lerobot.datasets import LeRobotDataset
from lerobot.envs.utils import env_to_policy_features
from lerobot.utils.constants import ACTION

from lerobot_modem.datasets import record
from lerobot_modem.envs import ModemPlanarPushEnvConfig
from lerobot_modem.envs.experts import make_expert
from lerobot_modem.online.config import ControlConfig, DemoConfig, EvalConfig, OnlineConfig
from lerobot_modem.online.engine import train
from lerobot_modem.policy import ModemV2Config
from lerobot_modem.robots import ModemSim, ModemSimConfig, SafetyStopError
from tests.online.helpers import tiny_online_policy

pytestmark = pytest.mark.slow
KEYS = ["observation.images.right"]


@pytest.fixture(scope="module")
def demos(tmp_path_factory):
    """Two scripted planar-push demos from the simulated env (as lerobot-record would give)."""
    root = tmp_path_factory.mktemp("demos") / "planar"
    env = gym.make("lerobot_modem/planar_push-v0", image_size=32)
    record(env, make_expert("planar_push"), root, "local/planar_demos", KEYS, 2, seed=3, fps=12.5,
           task_description=env.unwrapped.task_description)  # fmt: skip
    env.close()
    return root


def robot_run(out, demos, total=150, robot=None, **kw) -> OnlineConfig:
    return OnlineConfig(
        robot=robot or ModemSimConfig(task="planar_push", image_size=32, seed=5),
        policy=tiny_online_policy(seed_steps=100),
        demos=DemoConfig(repo_id="local/planar_demos", root=str(demos), num_episodes=2),
        eval=EvalConfig(freq=1000, episodes=1),
        output_dir=out, total_steps=total, bc_steps=5, initial_fit_updates=4, batch_size=8, save_freq=50,
        **kw,
    )  # fmt: skip


class Spy:
    """Records connect/disconnect/step calls of every ModemSim (the run builds its own robot)."""

    def __init__(self, monkeypatch, fail_at_step: int | None = None):
        self.connects, self.disconnects, self.steps, self.step_times = 0, 0, 0, []
        connect, disconnect, send = ModemSim.connect, ModemSim.disconnect, ModemSim.send_action
        spy = self

        def spy_connect(robot, calibrate=True):
            spy.connects += 1
            connect(robot, calibrate)

        def spy_disconnect(robot):
            spy.disconnects += int(robot.is_connected)
            disconnect(robot)

        def spy_send(robot, action):
            spy.steps += 1
            spy.step_times.append(time.perf_counter())
            if fail_at_step is not None and spy.steps == fail_at_step:
                raise SafetyStopError("reflex: recovery budget spent (injected)")
            return send(robot, action)

        monkeypatch.setattr(ModemSim, "connect", spy_connect)
        monkeypatch.setattr(ModemSim, "disconnect", spy_disconnect)
        monkeypatch.setattr(ModemSim, "send_action", spy_send)


def test_a_robot_run_goes_through_all_phases_at_12_5_hz(tmp_path, demos, monkeypatch):
    spy = Spy(monkeypatch)
    out = tmp_path / "run"
    result = train(robot_run(out, demos))
    with (out / "train_log.csv").open() as f:
        rows = list(csv.DictReader(f))
    assert [r["phase"] for r in rows] == ["seeding", "online", "online"]  # logged after the episode
    assert [int(r["env_step"]) for r in rows] == [50, 100, 150]
    # paced: 50 control steps per episode take at least 50 periods of 80 ms
    assert all(float(r["episode_seconds"]) >= 50 * 0.08 - 0.05 for r in rows)
    assert all(int(r["deadline_misses"]) >= 0 for r in rows)  # reported per episode
    gaps = np.diff(spy.step_times)
    assert np.median(gaps) == pytest.approx(0.08, abs=0.01)
    # 3 training episodes + 2 evaluation episodes (start, end) on the one robot
    assert spy.steps == 5 * 50 and spy.connects == 1 and spy.disconnects == 1
    evals = json.loads((out / "eval_log.json").read_text())
    assert [e["env_step"] for e in evals] == [0, 150] and evals[-1]["planner"] == "plan"
    ds = LeRobotDataset(
        "local/modem_sim_planar_push_online", root=out / "online_dataset", video_backend="pyav"
    )
    assert ds.meta.total_episodes == 3 and ds.meta.robot_type == "modem_sim" and ds.fps == 12.5
    assert set(KEYS) <= set(ds.meta.features)
    assert result["state"].env_step == 150


def test_an_error_on_the_robot_stops_it_and_keeps_the_finished_episodes(tmp_path, demos, monkeypatch, caplog):
    # step 1-50: evaluation at step 0; 51-100 the first training episode; fail inside the second
    spy = Spy(monkeypatch, fail_at_step=120)
    out = tmp_path / "run"
    with pytest.raises(SafetyStopError, match="recovery budget"):
        train(robot_run(out, demos))
    assert spy.connects == 1 and spy.disconnects == 1  # stopped
    assert "stopping the robot: SafetyStopError" in caplog.text and "--resume=true" in caplog.text
    ds = LeRobotDataset(
        "local/modem_sim_planar_push_online", root=out / "online_dataset", video_backend="pyav"
    )
    assert ds.meta.total_episodes == 1 and len(ds) == 50


def test_bad_configurations_fail_before_the_robot_connects(tmp_path, demos, monkeypatch):
    spy = Spy(monkeypatch)
    bin_pick = ModemSimConfig(task="bin_pick", image_size=32)  # 6-D action, left + right cameras
    with pytest.raises(ValueError, match=r"policy action size 5 != env action size 6 \(modem_sim_bin_pick\)"):
        cfg = robot_run(tmp_path / "a", demos, robot=bin_pick)
        planar = env_to_policy_features(ModemPlanarPushEnvConfig(image_size=32))
        cfg.policy.input_features = {k: v for k, v in planar.items() if k != ACTION}
        cfg.policy.output_features = {ACTION: planar[ACTION]}
        train(cfg)
    with pytest.raises(
        ValueError, match=r"demos local/planar_demos: missing features \['observation.images.left'\]"
    ):
        train(robot_run(tmp_path / "a2", demos, robot=bin_pick))
    from lerobot.datasets.dataset_tools import remove_feature

    unrewarded = tmp_path / "no_reward"  # as lerobot-record leaves demos before labelling
    remove_feature(
        LeRobotDataset("local/planar_demos", root=demos), "next.reward", unrewarded, "local/no_reward"
    )
    with pytest.raises(ValueError, match=r"demos local/no_reward: missing features \['next.reward'\]"):
        cfg = robot_run(tmp_path / "a3", demos)
        cfg.demos = DemoConfig(repo_id="local/no_reward", root=str(unrewarded), num_episodes=2)
        train(cfg)
    with pytest.raises(ValueError, match="demos.repo_id: a robot run learns from recorded demos"):
        cfg = robot_run(tmp_path / "b", demos)
        cfg.demos = DemoConfig()
        train(cfg)
    with pytest.raises(ValueError, match="exactly one of --env.type"):
        train(OnlineConfig(policy=ModemV2Config(), output_dir=tmp_path / "c"))
    with pytest.raises(ValueError, match="reward: the colour detector needs reward.camera"):
        cfg = robot_run(tmp_path / "d", demos)
        cfg.reward.source = "colour"
        train(cfg)
    with pytest.raises(
        ValueError,
        match="reward.source=drop_check: the post-episode test of bin_pick, got --robot.task=planar_push",
    ):
        cfg = robot_run(tmp_path / "f", demos)
        cfg.reward.source = "drop_check"
        train(cfg)
    with pytest.raises(
        ValueError, match=r"the drop test needs reward.camera, reward.window=\[row,col,half_size\]"
    ):
        cfg = robot_run(tmp_path / "g", demos, robot=bin_pick)
        cfg.reward.source, cfg.reward.camera = "drop_check", "left"
        train(cfg)
    with pytest.raises(
        ValueError, match="reward.source=upright_check: the post-episode test of in_hand_reorient, got"
    ):
        cfg = robot_run(tmp_path / "h", demos)
        cfg.reward.source = "upright_check"
        train(cfg)
    with pytest.raises(ValueError, match=r"the upright test needs reward.camera \(with depth\)"):
        in_hand = ModemSimConfig(task="in_hand_reorient", image_size=32)
        cfg = robot_run(tmp_path / "i", demos, robot=in_hand)
        cfg.reward.source, cfg.reward.camera, cfg.reward.mask = "upright_check", "left", [0, 8, 0, 8]
        train(cfg)
    with pytest.raises(ValueError, match="control: expected fps > 0"):
        train(robot_run(tmp_path / "e", demos, control=ControlConfig(fps=0)))
    assert spy.connects == 0


def test_a_post_episode_check_back_fills_the_stored_rewards(tmp_path, demos, monkeypatch):
    """The engine stores what a post-episode check (robot bin pick: the drop test) decided, in the
    replay, the online dataset (reward and success of every step) and the logged return."""
    seen: list[int] = []

    def check(states):  # the last 5 steps "after the lift", every other episode a success
        seen.append(len(states))
        held = len(seen) % 2 == 0
        rewards = np.zeros(len(states), np.float32)
        rewards[-5:] = float(held)
        return rewards, held

    monkeypatch.setattr("lerobot_modem.online.sources.robot_episode_check", lambda cfg, robot: check)
    out = tmp_path / "run"
    result = train(robot_run(out, demos, total=100))
    assert seen == [50, 50, 50, 50]  # eval, 2 training episodes, eval: every episode is checked
    with (out / "train_log.csv").open() as f:
        returns = [float(r["return"]) for r in csv.DictReader(f)]
    assert returns == [5.0, 0.0]  # training episodes 2 and 3 of the run (check calls 2 and 3)
    evals = json.loads((out / "eval_log.json").read_text())
    assert [e["success_rate"] for e in evals] == [0.0, 1.0] and evals[-1]["return_mean"] == 5.0
    ds = LeRobotDataset(
        "local/modem_sim_planar_push_online", root=out / "online_dataset", video_backend="pyav"
    )
    first = ds.hf_dataset.filter(lambda row: row["episode_index"] == 0)
    assert [float(r) for r in first["next.reward"]] == [0.0] * 45 + [1.0] * 5
    assert [bool(x) for x in first["next.success"]] == [False] * 45 + [True] * 5
    assert result["state"].episodes == 2
    replay = np.fromfile(out / "replay" / "reward.bin", dtype=np.float32)[:100]  # the online rows
    assert replay.tolist() == [0.0] * 45 + [1.0] * 5 + [0.0] * 50
