"""The checkpoint diagnostics in scripts/ run on a small state-mode checkpoint and end with their keys."""

import math
import subprocess
import sys
from pathlib import Path

import pytest
import torch

pytestmark = pytest.mark.slow
SCRIPTS = Path(__file__).resolve().parents[2] / "scripts"


def state_checkpoint(path: Path, env_step: int = 0) -> None:
    from lerobot.envs.utils import env_to_policy_features

    from lerobot_modem.envs import ModemInclinePushEnvConfig
    from lerobot_modem.policy import ModemV2Policy, make_modem_v2_pre_post_processors
    from tests.policy.conftest import tiny_config

    features = env_to_policy_features(ModemInclinePushEnvConfig(obs_type="state"))
    cfg = tiny_config(
        input_features={k: f for k, f in features.items() if k != "action"},
        output_features={"action": features["action"]},
        ensemble_size=3,
    )
    torch.manual_seed(0)
    policy = ModemV2Policy(cfg)
    policy.initialize_learned_from_bc()
    policy.set_env_step(env_step)
    pre, post = make_modem_v2_pre_post_processors(cfg, dataset_stats=None)
    policy.save_pretrained(path)
    pre.save_pretrained(path)
    post.save_pretrained(path)


def run_script(name: str, *args: str, timeout: int = 600) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, str(SCRIPTS / name), *args], capture_output=True, text=True, timeout=timeout
    )


def printed_keys(stdout: str) -> dict[str, str]:
    """The `key=value` lines a script ends with."""
    return dict(line.split("=", 1) for line in stdout.splitlines() if "=" in line and " " not in line)


def keys_on_a_checkpoint(tmp_path: Path, script: str, *args: str, env_step: int = 0) -> dict[str, str]:
    """`script` run on a fresh small state checkpoint of the incline push: its key=value lines
    (the run must succeed)."""
    state_checkpoint(tmp_path / "ckpt", env_step=env_step)
    proc = run_script(script, str(tmp_path / "ckpt"), "--env.type", "modem_incline_push", *args)
    assert proc.returncode == 0, proc.stderr[-3000:]
    return printed_keys(proc.stdout)


def test_eval_learned_actors_reports_every_actor_and_the_critics(tmp_path):
    state_checkpoint(tmp_path / "ckpt")
    proc = run_script(
        "eval_learned_actors.py", str(tmp_path / "ckpt"),
        "--env.type", "modem_incline_push", "--episodes", "1",
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr[-3000:]
    keys = printed_keys(proc.stdout)
    assert set(keys) == {f"success_actor_{i}" for i in range(3)} | {
        f"action_gap_learned_dim{j}" for j in range(3)
    } | {
        "q_bc_of_pi0",
        "q_learned_of_pi0",
        "q_learned_of_own_actor",
        "action_gap_learned",
        "action_gap_encoder_drift",
    }
    # right after the copy the learned actors are the BC actor: the same episode, the same outcome
    assert keys["success_actor_1"] == keys["success_actor_2"] == keys["success_actor_0"]
    assert float(keys["action_gap_learned"]) == float(keys["action_gap_encoder_drift"]) == 0.0
    # on the BC latent too; --episodes < 1 is refused with the field named
    proc = run_script(
        "eval_learned_actors.py", str(tmp_path / "ckpt"),
        "--env.type", "modem_incline_push", "--episodes", "1", "--latent", "bc",
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert "learned actors on the bc latent" in proc.stdout
    assert printed_keys(proc.stdout)["success_actor_1"] == keys["success_actor_0"]
    proc = run_script("eval_learned_actors.py", str(tmp_path / "ckpt"), "--episodes", "0", timeout=120)
    assert proc.returncode == 2 and "--episodes: expected an int >= 1, got 0" in proc.stderr


def test_eval_violations_splits_the_violations_by_mode_and_branch(tmp_path):
    # past seeding: the planner acts
    keys = keys_on_a_checkpoint(
        tmp_path, "eval_violations.py", "--episodes", "1", "--alpha", "0.5", env_step=10_000
    )
    for mode in ("explore", "deterministic"):
        assert int(keys[f"steps_{mode}"]) == 50  # one incline-push episode
        branches = [k for k in keys if k.startswith(f"violations_{mode}_")]
        assert {k.rsplit("_", 1)[1] for k in branches} <= {"bc", "model"}  # alpha 0.5: both can act
        assert int(keys[f"violations_{mode}"]) == sum(int(keys[k]) for k in branches)


def test_eval_violations_refuses_an_alpha_outside_0_1(tmp_path):
    proc = run_script(
        "eval_violations.py", str(tmp_path / "none"), "--alpha", "1.5",
        timeout=120,
    )  # fmt: skip
    assert proc.returncode == 2 and "--alpha: expected a float in [0, 1], got 1.5" in proc.stderr


def test_eval_branches_reports_each_mode(tmp_path):
    state_checkpoint(tmp_path / "ckpt", env_step=10_000)
    proc = run_script(
        "eval_branches.py", str(tmp_path / "ckpt"),
        "--env.type", "modem_incline_push", "--obs", "state", "--episodes", "1",
        "--modes", "bc_actor,bc_branch,alpha_0.5",
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr[-3000:]
    keys = printed_keys(proc.stdout)
    assert set(keys) == {
        f"{k}_{m}"
        for k in ("success", "success_official", "violations")
        for m in ("bc_actor", "bc_branch", "alpha_0.5")
    }
    assert "alpha_0.5      success" in proc.stdout and "alpha 0.50 (plan)" in proc.stdout


def test_eval_branches_refuses_an_unknown_mode_or_an_alpha_outside_0_1(tmp_path):
    for mode in ("alpha_1.5", "branch"):
        proc = run_script(
            "eval_branches.py", str(tmp_path / "none"), "--modes", mode,
            timeout=120,
        )  # fmt: skip
        assert proc.returncode == 2 and f"--modes: unknown ['{mode}']" in proc.stderr, proc.stderr


def test_eval_branches_sets_boolean_fields_by_name_and_refuses_other_words(tmp_path):
    state_checkpoint(tmp_path / "ckpt", env_step=10_000)
    run = [str(tmp_path / "ckpt"),
           "--env.type", "modem_incline_push", "--obs", "state", "--episodes", "1", "--modes", "bc_actor"]  # fmt: skip
    proc = run_script(
        "eval_branches.py", *run, "--set", "bc_branch_trust_ramp=False", "--set", "bc_branch_temperature=50"
    )
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert "set bc_branch_trust_ramp=False" in proc.stdout and "set bc_branch_temperature=50.0" in proc.stdout
    proc = run_script("eval_branches.py", *run, "--set", "bc_branch_trust_ramp=maybe")
    assert proc.returncode == 2 and "bc_branch_trust_ramp=maybe: expected true or false" in proc.stderr


def test_eval_branches_explores_at_the_modes_alpha(tmp_path):
    state_checkpoint(tmp_path / "ckpt", env_step=10_000)  # the schedule gives alpha 0.05 there
    proc = run_script(
        "eval_branches.py", str(tmp_path / "ckpt"),
        "--env.type", "modem_incline_push", "--obs", "state", "--episodes", "1",
        "--modes", "alpha_0.5,as_trained", "--explore",
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert "1 exploring episodes" in proc.stdout
    # exploring, the planner reads the schedule: the script pins it to the mode's alpha
    assert "alpha_0.5      success" in proc.stdout and "alpha 0.50 (plan)" in proc.stdout
    assert "as_trained     success" in proc.stdout and "alpha 0.05 (plan)" in proc.stdout


def test_eval_failures_sorts_the_episodes_and_counts_the_demos_per_start_bin(tmp_path):
    import gymnasium as gym

    from lerobot_modem.datasets import record
    from lerobot_modem.envs.experts import make_expert

    state_checkpoint(tmp_path / "ckpt")
    env = gym.make("lerobot_modem/incline_push-v0", obs_type="state")
    record(env, make_expert("incline_push"), tmp_path / "demos", "local/incline_demos", [], 2, seed=3,
           fps=12.5, task_description=env.unwrapped.task_description)  # fmt: skip
    env.close()
    proc = run_script(
        "eval_failures.py", str(tmp_path / "ckpt"),
        "--env.type", "modem_incline_push", "--obs", "state", "--episodes", "2", "--bins", "2",
        "--axis", "y", "--demos", str(tmp_path / "demos"), "--reward-model",
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr[-3000:]
    keys = printed_keys(proc.stdout)
    # the learned reward of every executed action, split by the reward the step got
    predicted = [float(keys[k]) for k in ("reward_pred_rewarded", "reward_pred_unrewarded") if k in keys]
    assert predicted and all(math.isfinite(v) for v in predicted), keys
    outcomes = [int(keys[f"episodes_{o}"]) for o in ("solved", "lost", "never")]
    assert sum(outcomes) == 2 and float(keys["success"]) == outcomes[0] / 2
    assert sum(int(keys[f"episodes_bin_{b}"]) for b in range(2)) == 2
    assert sum(int(keys[f"demos_bin_{b}"]) for b in range(2)) == 2  # both demos fall in a bin
    assert float(keys["bin_0_low"]) < float(keys["bin_0_high"]) == float(keys["bin_1_low"])


def test_eval_failures_sets_fields_and_reports_how_the_bc_branch_moves_pi0(tmp_path):
    state_checkpoint(tmp_path / "ckpt", env_step=10_000)  # past seeding: the BC branch plans
    run = [str(tmp_path / "ckpt"), "--env.type", "modem_incline_push", "--obs", "state", "--episodes", "1"]
    proc = run_script(
        "eval_failures.py", *run, "--mode", "bc_branch", "--set", "bc_branch_value_std_weight=-3"
    )
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert "set bc_branch_value_std_weight=-3.0" in proc.stdout
    keys = printed_keys(proc.stdout)
    # the untrained checkpoint never solves: every step starts off the goal
    assert "bc_q0_spread_on_goal" not in keys and float(keys["bc_q0_spread_off_goal"]) >= 0.0
    assert 0.0 < float(keys["bc_shift_off_goal"]) < 1.0
    # the BC actor alone: no BC-branch step to report
    assert "bc_shift_off_goal" not in printed_keys(run_script("eval_failures.py", *run).stdout)
    proc = run_script("eval_failures.py", *run, "--set", "no_such_field=1")
    assert proc.returncode == 2 and "expected FIELD=VALUE with a field of ModemV2Config" in proc.stderr


def test_eval_values_reports_the_critics_along_the_episodes_beside_their_returns(tmp_path):
    keys = keys_on_a_checkpoint(tmp_path, "eval_values.py", "--episodes", "2", "--steps", "0,49,50")
    group = "solved" if float(keys["success"]) > 0 else "unsolved"
    for t in (0, 49):  # a 50-step episode: step 50 is past its end and reported for no episode
        for name in ("q0", "q_learned", "return"):
            assert math.isfinite(float(keys[f"{name}_t{t}_{group}"]))
    assert not any(k.startswith(("q0_t50", "return_t50")) for k in keys)
    proc = run_script("eval_values.py", str(tmp_path / "ckpt"), "--steps", "-1", timeout=120)
    assert proc.returncode == 2 and "--steps: expected comma-separated ints >= 0" in proc.stderr


def test_eval_values_auc():
    sys.path.insert(0, str(SCRIPTS))
    from eval_values import auc

    assert auc([2.0, 3.0], [1.0]) == 1.0 and auc([1.0], [1.0, 2.0]) == 0.25
    assert math.isnan(auc([], [1.0]))


def test_eval_failures_outcome_and_bins():
    sys.path.insert(0, str(SCRIPTS))
    from eval_failures import bin_counts, bin_edges, exit_step, goal_frame, outcome

    assert [outcome(s) for s in ([False, True], [True, False], [False, False])] == ["solved", "lost", "never"]
    exits = [exit_step(s) for s in ([False, True], [True, True, False, True, False], [False])]
    assert exits == [None, 4, None]
    # pushed along -y from y 0.3 to the goal at y -0.1: 2 cm further is + 0.02 along, 1 cm in x across
    along, across = goal_frame([0.5, 0.3, 0.85], [0.5, -0.1, 0.85], [0.51, -0.12, 0.85])
    assert abs(along - 0.02) < 1e-9 and abs(across - 0.01) < 1e-9
    assert goal_frame([0.5, 0.3], [0.5, -0.1], [0.5, 0.0])[0] < 0  # short of the goal
    edges = bin_edges([0.0, 1.0, 0.5], 2)
    counts, index = bin_counts([0.0, 0.49, 0.5, 1.0], edges)
    assert list(edges) == [0.0, 0.5, 1.0] and list(counts) == [2, 2] and list(index) == [0, 0, 1, 1]
    assert len(bin_edges([0.3, 0.3], 3)) == 4  # one start value: bins around it, not a zero width


def test_eval_failures_refuses_a_task_without_an_object_and_bad_bins(tmp_path):
    proc = run_script(
        "eval_failures.py", str(tmp_path / "none"), "--bins", "0",
        timeout=120,
    )  # fmt: skip
    assert proc.returncode == 2 and "--bins: expected an int >= 1, got 0" in proc.stderr
    state_checkpoint(tmp_path / "ckpt")  # refused before it acts: the env is checked first
    proc = run_script(
        "eval_failures.py", str(tmp_path / "ckpt"),
        "--env.type", "modem_in_hand_reorient", "--obs", "state", "--episodes", "1",
    )  # fmt: skip
    assert (
        proc.returncode == 1
        and "--env.type modem_in_hand_reorient: the env has no object_position" in proc.stderr
    )


def test_bc_data_check_retrains_the_bc_phase_on_more_demos_added_successes_or_bc_draws(tmp_path):
    def check(out, *extra):
        proc = run_script(
            "bc_data_check.py", "--scale", "tiny", "--seed", "1",
            "--output-dir", str(out), "--episodes", "1", *extra,
        )  # fmt: skip
        assert proc.returncode == 0, proc.stderr[-3000:]
        return printed_keys(proc.stdout)

    keys = check(tmp_path / "more", "--num-demos", "3", "--train-seed", "7", "--explore-episodes", "1")
    assert (keys["demos"], keys["extra_episodes"], keys["train_seed"]) == ("3", "0", "7")
    assert 0.0 <= float(keys["success_explore"]) <= 1.0
    assert 0.0 <= float(keys["success_eval"]) <= 1.0 and 0.0 <= float(keys["success_heldout"]) <= 1.0
    # a dataset without a success column is taken as demonstrations: every episode is added;
    # with two BC draws, each is evaluated
    keys = check(tmp_path / "added", "--add-successes", str(tmp_path / "more" / "demos"), "--bc-draws", "2")
    assert (keys["demos"], keys["extra_episodes"]) == ("2", "3")  # the tiny scale's 2 demos + 3
    assert keys["train_seed"] == "1" and "success_explore_draw0" not in keys  # the run's own; no exploring
    assert keys["draws"] == "2" and "success_eval" not in keys and "success_eval_draw2" not in keys
    for i in (0, 1):
        assert 0.0 <= float(keys[f"success_eval_draw{i}"]) <= 1.0
        assert 0.0 <= float(keys[f"success_heldout_draw{i}"]) <= 1.0


def test_bc_data_check_refuses_a_used_folder_and_an_unknown_scale(tmp_path):
    (tmp_path / "used").mkdir()
    (tmp_path / "used" / "file").write_text("")
    for extra, message in (
        (["--output-dir", str(tmp_path / "used")], "is not empty; pass a new folder"),
        (["--output-dir", str(tmp_path / "new"), "--scale", "huge"], "--scale: 'huge' is not a scale"),
        (["--output-dir", str(tmp_path / "new"), "--num-demos", "0"], "--num-demos: expected an int >= 1"),
        (["--output-dir", str(tmp_path / "new"), "--bc-draws", "0"], "--bc-draws: expected an int >= 1"),
    ):
        proc = run_script(
            "bc_data_check.py", "--seed", "1", *extra,
            timeout=120,
        )  # fmt: skip
        assert proc.returncode == 2 and message in proc.stderr, proc.stderr


def bc_draw_rows(path: Path, *, explore_of_draw_1: bool = True) -> Path:
    """A bc_data_check.py CSV of one run seed (7) and two draws: draw 1 is far better."""
    header = "scale,seed,data,demos,extra_episodes,train_seed,acting,eval_seeds,episodes,success,success_official,violations"
    rows = [
        "cpu_state_bc_draws,7,d,10,0,7,deterministic,71000,100,0.2,0.2,0",
        "cpu_state_bc_draws,7,d,10,0,7,deterministic,10000,30,0.3,0.3,0",
        "cpu_state_bc_draws,7,d,10,0,7,exploring (the seeding policy),71000,40,0.1,0.1,0",
        "cpu_state_bc_draws,7,d,10,0,104736,deterministic,71000,100,0.9,0.9,0",
        "cpu_state,7,d,10,0,7,deterministic,71000,100,0.5,0.5,0",  # another scale: ignored
    ]
    if explore_of_draw_1:
        rows.append("cpu_state_bc_draws,7,d,10,0,104736,exploring (the seeding policy),71000,40,0.9,0.9,0")
    path.write_text("\n".join([header, *rows]) + "\n")
    return path


def test_simulate_bc_choice_finds_the_better_draw_with_more_episodes(tmp_path):
    table = bc_draw_rows(tmp_path / "draws.csv")
    proc = run_script(
        "simulate_bc_choice.py", "--csv", str(table), "--episodes", "2,40", "--repetitions", "200"
    )
    assert proc.returncode == 0, proc.stderr[-3000:]
    keys = {k: float(v) for k, v in printed_keys(proc.stdout).items()}
    assert keys["heldout_own_s7"] == 0.2 and keys["heldout_best_s7"] == 0.9
    assert keys["p_best_s7_n40"] > 0.95 and keys["heldout_chosen_s7_n40"] > 0.85
    assert keys["p_best_s7_n2"] < keys["p_best_s7_n40"]
    # the committed measurements parse (every run seed with all its draws)
    proc = run_script("simulate_bc_choice.py", "--episodes", "1", "--repetitions", "1", "--rule", "uniform")
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert {"heldout_own_s2", "heldout_own_s3", "heldout_own_s4"} <= set(printed_keys(proc.stdout))


def test_simulate_bc_choice_refuses_a_draw_without_its_exploring_row_and_bad_counts(tmp_path):
    table = bc_draw_rows(tmp_path / "draws.csv", explore_of_draw_1=False)
    proc = run_script("simulate_bc_choice.py", "--csv", str(table))
    assert proc.returncode != 0 and "train_seed [104736]" in proc.stderr and "exploring" in proc.stderr
    proc = run_script("simulate_bc_choice.py", "--csv", str(table), "--episodes", "20,x")
    assert proc.returncode == 2 and "--episodes" in proc.stderr
    proc = run_script("simulate_bc_choice.py", "--csv", str(table), "--scale", "cpu_pixels64_bc_draws")
    assert proc.returncode != 0 and "no rows of scale 'cpu_pixels64_bc_draws'" in proc.stderr


def test_replay_rewards_counts_entries_and_exits():
    sys.path.insert(0, str(SCRIPTS))
    from replay_rewards import reward_edges

    # episode 1: on at its first step, off, on again, ends on; episode 2: on, then off at the end
    reward = [1, 0, 1, 1, 0, 1, 0]
    start = [0, 0, 0, 0, 4, 4, 4]
    assert reward_edges(reward, start) == {
        "episodes": 2,
        "rewarded_steps": 4,
        "rewarded_episodes": 2,
        "entries": 3,
        "exits": 2,
        "end_rewarded": 1,
    }
    # a reward run does not continue across an episode boundary: the next episode's step is an entry
    assert reward_edges([1, 1], [0, 1])["entries"] == 2
    with pytest.raises(ValueError, match="episode_start"):
        reward_edges([1, 0], [0, 2])


def test_replay_rewards_refuses_demos_without_rewards(tmp_path):
    from tests.online.test_bad_inputs import tiny_dataset

    sys.path.insert(0, str(SCRIPTS))
    from replay_rewards import demo_rows

    tiny_dataset(tmp_path / "demos", reward=False)
    with pytest.raises(ValueError, match="next.reward"):
        demo_rows(tmp_path)


@pytest.mark.slow
def test_replay_rewards_reads_a_runs_demos_and_replay(tiny_comparison):
    import csv

    out, _ = tiny_comparison
    run = out / "runs" / "modem_v2" / "seed1"
    result = run_script("replay_rewards.py", str(run))
    assert result.returncode == 0, result.stderr
    keys = {k: int(v) for k, v in printed_keys(result.stdout).items()}
    with (run / "train_log.csv").open(newline="") as f:
        episodes = list(csv.DictReader(f))
    # the replay holds every training episode, and planar push's return counts its rewarded steps
    assert keys["online_episodes"] == len(episodes)
    assert keys["online_rewarded_steps"] == round(sum(float(e["return"]) for e in episodes))
    # the scripted expert's demos reach the goal and stay: one entry each, no exit
    assert keys["demos_episodes"] == keys["demos_entries"] == keys["demos_end_rewarded"] == 2
    assert keys["demos_exits"] == 0 and keys["demos_rewarded_steps"] > 0
    missing = run_script("replay_rewards.py", str(run), "--checkpoint", "000009999")
    assert missing.returncode == 2 and "000009999" in missing.stderr and "Traceback" not in missing.stderr
