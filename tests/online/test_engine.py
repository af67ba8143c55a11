"""The online engine end to end at tiny scale on the simulated planar push."""

import csv
import json
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

from lerobot_modem.envs import ModemPlanarPushEnvConfig
from lerobot_modem.online import engine
from lerobot_modem.online.config import DemoConfig, EvalConfig, OnlineConfig
from lerobot_modem.online.engine import train
from lerobot_modem.policy import ModemV2Policy
from lerobot_modem.policy.schedules import agency_alpha, demo_fraction, planning_horizon
from tests.online.helpers import tiny_online_policy

pytestmark = pytest.mark.slow


def tiny(out, total=200, **kw) -> OnlineConfig:
    return OnlineConfig(
        env=ModemPlanarPushEnvConfig(image_size=32),
        policy=tiny_online_policy(seed_steps=100),
        demos=DemoConfig(num_episodes=2, fraction_steps=400),
        eval=EvalConfig(freq=100, episodes=2),
        output_dir=out, total_steps=total, bc_steps=5, initial_fit_updates=4, batch_size=8, save_freq=100,
        **kw,
    )  # fmt: skip


def read_log(out):
    with (out / "train_log.csv").open() as f:
        return list(csv.DictReader(f))


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    out = tmp_path_factory.mktemp("online") / "run"
    return out, train(tiny(out))


def test_all_phases_run_and_schedules_follow_the_env_step(run):
    out, result = run
    rows = read_log(out)
    assert [r["phase"] for r in rows] == ["seeding", "online", "online", "online"]
    for row in rows:
        start = int(row["env_step"]) - 50  # alpha and H are fixed at the episode start
        assert float(row["alpha"]) == pytest.approx(agency_alpha(start, 100, 100, True))
        assert int(row["horizon"]) == planning_horizon(start, 1, 3, 100)
        assert float(row["demo_fraction"]) == pytest.approx(
            demo_fraction(int(row["env_step"]), 0.75, 0.25, 400)
        )
    assert float(rows[-1]["alpha"]) == 0.5 and int(rows[-1]["horizon"]) == 3
    # online updates: UTD 1 (50 per episode) after the initial fit of 4 updates
    assert [int(r["updates"]) for r in rows] == [5 + 0, 5 + 4, 5 + 54, 5 + 104]


def test_batches_mix_demos_at_the_scheduled_fraction(run):
    out, _ = run
    for row in read_log(out)[2:]:
        expected = round(8 * demo_fraction(int(row["env_step"]), 0.75, 0.25, 400)) / 8
        assert float(row["demo_batch_fraction"]) == pytest.approx(expected)


def test_priorities_change_after_updates(run):
    out, _ = run
    state = np.load(out / "checkpoints" / "last" / "training_state" / "replay_online.npz")
    valid = state["priority"][state["priority"] > 0]
    assert len(valid) > 0 and len(np.unique(valid)) > 10  # new data starts at one max priority


def test_evaluation_log_plot_and_checkpoint(run):
    out, result = run
    evals = json.loads((out / "eval_log.json").read_text())
    assert [e["env_step"] for e in evals] == [0, 100, 200]
    assert evals[0]["planner"] == "actor" and evals[-1]["planner"] == "plan"
    for e in evals:
        assert e["mode"] == "deterministic" and len(e["violations_per_episode"]) == 2
        assert 0.0 <= e["success_rate"] <= 1.0
    assert result["plot"].exists() and result["plot"].stat().st_size > 5000
    policy = ModemV2Policy.from_pretrained(out / "checkpoints" / "last" / "pretrained_model")
    assert int(policy.env_step) == 200
    assert (out / "checkpoints" / "last" / "pretrained_model" / "policy_preprocessor.json").exists()


def test_resume_continues_the_same_run(run):
    out, _ = run
    before = np.load(out / "checkpoints" / "last" / "training_state" / "replay_online.npz")
    result = train(tiny(out, total=250, resume=True))
    rows = read_log(out)
    assert [int(r["env_step"]) for r in rows][-2:] == [200, 250]
    assert result["state"].episodes == 5
    after = np.load(out / "checkpoints" / "last" / "training_state" / "replay_online.npz")
    assert int(after["size"]) == int(before["size"]) + 50
    assert np.array_equal(after["episode_start"][: int(before["size"])], before["episode_start"])


def test_resume_with_another_config_is_refused(run):
    out, _ = run
    cfg = tiny(out, total=300, resume=True)
    cfg.batch_size = 16
    with pytest.raises(ValueError, match="another config.*batch_size"):
        train(cfg)


def test_existing_output_dir_without_resume_is_refused(run):
    out, _ = run
    with pytest.raises(FileExistsError, match="resume"):
        train(tiny(out))


def test_policy_for_another_action_size_is_refused(tmp_path):
    from lerobot_modem.envs import ModemInclinePushEnvConfig

    cfg = tiny(tmp_path / "run")
    cfg.env = ModemInclinePushEnvConfig(image_size=32)  # 3-D action
    cfg.policy.input_features = {}
    from lerobot.configs.types import FeatureType, PolicyFeature

    cfg.policy.input_features = {
        "observation.images.top": PolicyFeature(FeatureType.VISUAL, (3, 32, 32)),
        "observation.state": PolicyFeature(FeatureType.STATE, (23,)),
    }
    cfg.policy.output_features = {"action": PolicyFeature(FeatureType.ACTION, (5,))}
    with pytest.raises(ValueError, match="action size 5 != env action size 3"):
        train(cfg)


def test_state_mode_runs_every_phase_without_pixels(tmp_path):
    """obs_type=state: proprioception + the privileged object state, no camera anywhere (demos,
    replay, online dataset, planner, evaluation)."""
    from lerobot.datasets import LeRobotDataset

    out = tmp_path / "run"
    cfg = tiny(out, total=150)
    cfg.env = ModemPlanarPushEnvConfig(obs_type="state")
    result = train(cfg)
    assert [r["phase"] for r in read_log(out)] == ["seeding", "online", "online"]
    policy = result["policy"]
    assert policy.config.camera_names == [] and "observation.environment_state" in policy.config.state_keys
    online = LeRobotDataset("local/modem_planar_push_online", root=result["dataset"])
    assert "observation.environment_state" in online.meta.features
    assert not [k for k in online.meta.features if k.startswith("observation.images")]
    assert online.meta.total_episodes == 3
    evals = json.loads((out / "eval_log.json").read_text())
    assert {"success_rate", "success_rate_official"} <= set(evals[-1])


def test_torque_penalty_reaches_the_replay_and_the_dataset(tmp_path):
    """--policy.method=modem_v1_torque_penalty: the update's rewards are r - c * ||tau||."""
    from lerobot.datasets import LeRobotDataset

    out = tmp_path / "run"
    cfg = tiny(out, total=100)
    cfg.policy = tiny_online_policy(seed_steps=100, method="modem_v1_torque_penalty", torque_penalty=0.01)
    result = train(cfg)
    online = LeRobotDataset("local/modem_planar_push_online", root=result["dataset"])
    rewards = np.asarray(online.hf_dataset.with_format(None)["next.reward"]).reshape(-1)
    success = np.asarray(online.hf_dataset.with_format(None)["next.success"]).reshape(-1)
    assert (rewards[~success] < 0).all()  # holding the arm up takes torque: every step pays
    replay_rewards = np.fromfile(out / "replay" / "reward.bin", dtype=np.float32)[:100]
    np.testing.assert_allclose(replay_rewards, rewards)  # what the update samples


def test_violation_penalty_reaches_the_replay_and_the_dataset(tmp_path, monkeypatch):
    """--policy.violation_penalty=c: every step the monitor flags costs c in the update's rewards,
    the task return (and success) stay the task's own."""
    from lerobot.datasets import LeRobotDataset

    from lerobot_modem.envs.safety import StepSafety

    # the monitor flags every step: the planar push's tiny run would otherwise have none to show
    monkeypatch.setattr(StepSafety, "violation", property(lambda self: True))
    out = tmp_path / "run"
    cfg = tiny(out, total=100)
    cfg.policy = tiny_online_policy(seed_steps=100, violation_penalty=0.5)
    result = train(cfg)
    online = LeRobotDataset("local/modem_planar_push_online", root=result["dataset"])
    rewards = np.asarray(online.hf_dataset.with_format(None)["next.reward"]).reshape(-1)
    success = np.asarray(online.hf_dataset.with_format(None)["next.success"]).reshape(-1)
    np.testing.assert_allclose(rewards, success.astype(np.float32) - 0.5)
    replay_rewards = np.fromfile(out / "replay" / "reward.bin", dtype=np.float32)[:100]
    np.testing.assert_allclose(replay_rewards, rewards)  # what the update samples
    log = read_log(out)
    assert all(float(row["return"]) >= 0 for row in log)  # the task's return, without the cost


def test_the_replay_and_a_resumed_read_mark_each_episodes_success(tmp_path, monkeypatch):
    """Every replay row carries its episode's success, the same flag the online dataset's last
    frame records, and reading the dataset back (resume) gives the same flags; a run whose
    actors' pull reads them (actor_pull_target='successes') trains through every phase, and so
    does one whose critics' targets read the replay's returns (value_floor='return'): every
    model update gets them."""
    from lerobot.datasets import LeRobotDataset

    from lerobot_modem.envs.planar_push import PlanarPushEnv
    from lerobot_modem.online.demos import read_episodes
    from lerobot_modem.online.learner import Learner
    from lerobot_modem.policy import RETURN_TO_GO

    real_update, returns_seen = Learner.update, []

    def update(self, batch, *args, **kwargs):
        if self.phase != "bc":
            returns_seen.append(RETURN_TO_GO in batch)
        return real_update(self, batch, *args, **kwargs)

    monkeypatch.setattr(Learner, "update", update)

    real_reset = PlanarPushEnv.reset

    def reset(self, **kwargs):  # every other episode of an env counts as solved
        self._test_solved = not getattr(self, "_test_solved", True)
        return real_reset(self, **kwargs)

    monkeypatch.setattr(PlanarPushEnv, "reset", reset)
    monkeypatch.setattr(PlanarPushEnv, "_is_solved", lambda self: getattr(self, "_test_solved", False))
    out = tmp_path / "run"
    cfg = tiny(out, total=200)
    cfg.policy = tiny_online_policy(seed_steps=100, actor_pull_target="successes", value_floor="return")
    result = train(cfg)
    assert [e["env_step"] for e in result["state"].evals] == [0, 100, 200]
    assert returns_seen and all(returns_seen)
    online = LeRobotDataset("local/modem_planar_push_online", root=result["dataset"])
    rows = online.hf_dataset.with_format(None)
    index = np.asarray(rows["episode_index"])
    last = np.asarray(rows["next.success"]).reshape(-1)[
        [np.flatnonzero(index == e)[-1] for e in np.unique(index)]
    ]
    assert last.any() and not last.all()
    replay = np.fromfile(out / "replay" / "success.bin", dtype=np.bool_)[: len(index)]
    np.testing.assert_array_equal(replay, last[index])
    assert [e.success for e in read_episodes(online, [], len(last))] == last.tolist()


def test_replay_caches_the_bc_encoders_features_of_every_stored_row(run):
    """Each stored row holds the frozen BC encoder's camera parts under every shift: what the
    BC critic's latents are read from at an update (they must equal a fresh computation)."""
    import torch

    from lerobot_modem.policy.layers import all_shifts

    out, result = run
    policy = result["policy"]
    cams, shifts, latent = policy.bc_feature_shape()
    assert shifts == len(all_shifts(policy.shift_pad)[0]) > 1
    size = int(np.load(out / "checkpoints" / "last" / "training_state" / "replay_online.npz")["size"])
    cached = np.memmap(out / "replay" / "bc_features.bin", dtype=np.float32, mode="r")
    cached = cached.reshape(-1, cams, shifts, latent)[:size]
    frames = np.memmap(out / "replay" / "images_0.bin", dtype=np.uint8, mode="r").reshape(-1, 32, 32, 3)
    rows = np.array([0, 1, 77, size - 1])
    starts = np.array([r - r % 50 for r in rows])
    stack = np.stack([np.maximum(rows - 1, starts), rows], 1)  # frame stack 2, first frame repeated
    images = torch.from_numpy(frames[stack]).permute(0, 1, 4, 2, 3).float() / 255
    fresh = policy.bc_camera_features({"observation.images.right": images})
    np.testing.assert_allclose(cached[rows], fresh.numpy(), rtol=1e-4, atol=1e-5)


def run_gated(tmp_path, monkeypatch, gate_successes: list[float], **policy) -> tuple[Path, list]:
    """A 200-step state run (seeding to 100, the ramp to 200) that evaluates every 50 steps
    under the success gate, its gate evaluations scoring `gate_successes`. Returns the run's
    folder and (seed, episodes, alpha acted at) per evaluation."""
    from lerobot_modem.online import engine

    scripted, calls, real = iter(gate_successes), [], engine.evaluate

    def evaluate(env, policy, pre, post, episodes, seed):
        calls.append((seed, episodes, policy.plan_settings(explore=False).alpha))
        result = real(env, policy, pre, post, episodes, seed)
        return {**result, "success_rate": next(scripted)} if seed == 60_000 else result

    monkeypatch.setattr(engine, "evaluate", evaluate)
    out = tmp_path / "run"
    cfg = tiny(out, total=200)
    cfg.env = ModemPlanarPushEnvConfig(obs_type="state")
    cfg.policy = tiny_online_policy(seed_steps=100, agency_gate_step=0.5, **policy)
    cfg.eval = EvalConfig(freq=50, episodes=1, gate_episodes=2)
    train(cfg)
    return out, calls


def test_a_gated_alpha_moves_on_the_gate_episodes_only(tmp_path, monkeypatch):
    """agency_gate_step: each evaluation is followed by one on the gate's own seeds; its success
    moves the alpha cap, which the next episodes act under, and the checkpoint keeps it."""
    # gate successes at steps 0, 50, 100, 150, 200
    out, calls = run_gated(tmp_path, monkeypatch, [0.5, 0.5, 0.5, 0.0, 0.5])
    assert [(seed, episodes) for seed, episodes, _ in calls] == [(10_000, 1), (60_000, 2)] * 5
    evals = json.loads((out / "eval_log.json").read_text())
    assert [e["agency_cap"] for e in evals] == [0.5, 0.5, 0.5, 0.0, 0.5]
    assert [e["gate_success"] for e in evals] == [0.5, 0.5, 0.5, 0.0, 0.5]
    # the schedule says 0 for the episode from step 100 and 0.5 from 150; the gate's cap after
    # the evaluation at 150 (0.0) takes that back
    assert [float(r["alpha"]) for r in read_log(out)] == [0.0, 0.0, 0.0, 0.0]
    policy = ModemV2Policy.from_pretrained(out / "checkpoints" / "last" / "pretrained_model")
    assert policy.agency_gate.tolist() == [0.5, 0.5, 0.0]


def test_a_probing_gate_evaluates_the_next_alpha_before_the_agent_acts_at_it(tmp_path, monkeypatch):
    """agency_gate_probe: once the policy plans, the gate's episodes run at the alpha the cap
    would move to, and the cap moves there only when they did no worse; the reported
    evaluation and the training episodes never run at an alpha no gate evaluation tried."""
    out, calls = run_gated(tmp_path, monkeypatch, [0.5, 0.5, 0.5, 0.0, 0.5], agency_gate_probe=True)
    # the schedule: 0 up to step 100, 0.5 at 150, 1 at 200. While seeding the gate only sets the
    # bar (the BC actor acts); at 100 it tries 0.5 (no worse: cap 0.5), at 150 it tries 1 (worse:
    # the cap stays at 0.5), at 200 it tries 1 again (no worse: cap 1)
    assert [a for seed, _, a in calls if seed == 60_000] == [0.0, 0.0, 0.5, 1.0, 1.0]
    assert [a for seed, _, a in calls if seed == 10_000] == [0.0, 0.0, 0.0, 0.5, 0.5]
    evals = json.loads((out / "eval_log.json").read_text())
    assert [e["gate_alpha"] for e in evals] == [0.0, 0.0, 0.5, 1.0, 1.0]
    assert [e["agency_cap"] for e in evals] == [0.0, 0.0, 0.5, 0.5, 1.0]
    assert [float(r["alpha"]) for r in read_log(out)] == [0.0, 0.0, 0.0, 0.5]


def test_a_branch_gate_hands_alpha_over_only_while_the_model_branch_does_no_worse(tmp_path, monkeypatch):
    """agency_gate_rule='branches': once the policy plans, each gate evaluation runs the BC branch
    (alpha 0) and then the model branch (alpha 1) on the gate's seeds; the cap moves a step up
    when the model branch did no worse and back to 0 when it did worse. No gate while seeding."""
    # (BC branch, model branch) at steps 100, 150, 200: tie -> 0.5, better -> 1, worse -> 0
    scores = [0.5, 0.5, 0.4, 0.6, 0.5, 0.0]
    out, calls = run_gated(tmp_path, monkeypatch, scores, agency_gate_rule="branches")
    assert [a for seed, _, a in calls if seed == 60_000] == [0.0, 1.0] * 3
    assert [(seed, episodes) for seed, episodes, _ in calls if seed == 60_000] == [(60_000, 2)] * 6
    evals = json.loads((out / "eval_log.json").read_text())
    assert ["agency_cap" in e for e in evals] == [False, False, True, True, True]
    assert [e["agency_cap"] for e in evals[2:]] == [0.5, 1.0, 0.0]
    assert [(e["gate_success_bc"], e["gate_success_model"]) for e in evals[2:]] == [
        (0.5, 0.5),
        (0.4, 0.6),
        (0.5, 0.0),
    ]
    # the schedule: 0 at the episode from step 100, 0.5 from 150 (under the cap of 1 set at 150);
    # the reported evaluation at 200 ran at the cap the gate at 150 set (1), before its own gate
    assert [float(r["alpha"]) for r in read_log(out)] == [0.0, 0.0, 0.0, 0.5]
    assert [a for seed, _, a in calls if seed == 10_000] == [0.0, 0.0, 0.0, 0.5, 1.0]
    policy = ModemV2Policy.from_pretrained(out / "checkpoints" / "last" / "pretrained_model")
    assert policy.agency_gate.tolist() == [0.0, 0.5, 0.0]


@pytest.mark.parametrize(
    "gate_seed, gate_episodes, field",
    [(10_020, None, "eval.gate_seed"), (9_950, 100, "eval.gate_seed"), (60_000, 0, "eval.gate_episodes")],
)
def test_a_gate_whose_episodes_overlap_the_evaluation_is_refused(tmp_path, gate_seed, gate_episodes, field):
    cfg = tiny(tmp_path / "run")
    cfg.policy = tiny_online_policy(seed_steps=100, agency_gate_step=0.5)
    cfg.eval = EvalConfig(freq=50, episodes=30, seed=10_000, gate_seed=gate_seed, gate_episodes=gate_episodes)
    with pytest.raises(ValueError, match=field):
        cfg.validate()


@pytest.mark.parametrize("utd_ratio", [1, 3])
def test_online_updates_per_episode_follow_the_utd_ratio(utd_ratio, monkeypatch, tmp_path):
    """`utd_ratio` x the episode's length updates online; the initial fit keeps its own count."""
    calls = []
    monkeypatch.setattr(engine, "update", lambda run, fraction: calls.append(fraction) or {"loss": 0.0})
    cfg = tiny(tmp_path, utd_ratio=utd_ratio)
    learner = SimpleNamespace(set_phase=lambda phase: None)
    state = SimpleNamespace(phase="seeding", env_step=100)
    run = SimpleNamespace(
        cfg=cfg, state=state, learner=learner, policy=SimpleNamespace(config=cfg.policy), draws=None
    )
    engine.train_after_episode(run, 50)  # the seeding steps are done: the initial fit
    assert (len(calls), state.phase) == (cfg.initial_fit_updates, "online")
    engine.train_after_episode(run, 50)
    assert len(calls) == cfg.initial_fit_updates + utd_ratio * 50


@pytest.mark.parametrize("value", [0, -1, 1.5, True])
def test_utd_ratio_must_be_a_positive_int(value, tmp_path):
    cfg = tiny(tmp_path, utd_ratio=value)
    with pytest.raises(ValueError, match="utd_ratio: expected"):
        cfg.validate()
