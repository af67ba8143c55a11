"""`lerobot-modem-compare`: statistics, writers and resumption on synthetic run folders, the CLI's
errors, and one end-to-end comparison at the tiny scale through the real engine."""

from __future__ import annotations

import csv
import dataclasses
import json
import math
from pathlib import Path

import numpy as np
import pytest

from lerobot_modem.online import compare
from lerobot_modem.online.compare import (
    CURVE_COLUMNS,
    RESULT_COLUMNS,
    SCALES,
    CompareError,
    MeanCI,
    RunLogs,
    Scale,
)

TINY = SCALES["tiny"]


# ---------------------------------------------------------------------------------------------
# synthetic runs: the files the engine writes
# ---------------------------------------------------------------------------------------------


def evaluation(step: int, success: float, violations: int, official: float | None = None) -> dict:
    result = {
        "env_step": step, "phase": "online" if step else "seeding", "success_rate": success,
        "violations_total": violations, "violations_per_episode": [violations, 0], "return_mean": 0.0,
        "mode": "deterministic", "alpha": 0.5, "planner": "plan",
    }  # fmt: skip
    if official is not None:
        result["success_rate_official"] = official
    return result


def write_run(
    run_dir: Path,
    evals: list[dict],
    episode_violations: list[int],
    episode_length: int = 50,
    done: dict | None = None,
    checkpoint: bool = True,
) -> Path:
    """A run folder as the engine leaves it (+ the comparison's done.json when `done` is given)."""
    run_dir.mkdir(parents=True, exist_ok=True)
    (run_dir / "eval_log.json").write_text(json.dumps(evals))
    with (run_dir / "train_log.csv").open("w", newline="") as f:
        writer = csv.DictWriter(
            f, fieldnames=["env_step", "episode", "phase", "return", "success", "violations"]
        )
        writer.writeheader()
        for i, v in enumerate(episode_violations):
            writer.writerow(
                {"env_step": (i + 1) * episode_length, "episode": i + 1, "phase": "online", "return": 0.0,
                 "success": False, "violations": v}
            )  # fmt: skip
    if checkpoint:
        (run_dir / "checkpoints" / "last").mkdir(parents=True, exist_ok=True)
    if done is not None:
        (run_dir / "done.json").write_text(json.dumps(done))
    return run_dir


def done_marker(scale: Scale = TINY, minutes: float = 1.5) -> dict:
    return {"scale": scale.name, "scale_config": scale.as_dict(), "minutes": minutes}


def read_csv(path: Path) -> list[dict]:
    with path.open(newline="") as f:
        return list(csv.DictReader(f))


@pytest.fixture
def synthetic_comparison(tmp_path):
    """Two methods x two seeds of the tiny scale, finished, with known numbers."""
    out = tmp_path / "cmp"
    numbers = {  # (method, seed): (final success, training violations per episode, final eval violations)
        ("modem_v2", 1): (0.5, [0, 1, 0], 0),
        ("modem_v2", 2): (1.0, [0, 0, 1], 2),
        ("bc", 1): (0.0, [2, 3, 1], 4),
        ("bc", 2): (0.5, [1, 1, 0], 6),
    }
    for (method, seed), (success, violations, eval_violations) in numbers.items():
        evals = [
            evaluation(0, 0.0, 1, official=0.0),
            evaluation(150, success, eval_violations, official=success / 2),
        ]
        write_run(compare.run_dir_of(out, method, seed), evals, violations, done=done_marker())
    return out


# ---------------------------------------------------------------------------------------------
# statistics
# ---------------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "df, expected", [(1, 12.7062047), (2, 4.3026527), (4, 2.7764451), (9, 2.2621572), (29, 2.0452296)]
)
def test_student_t_quantile_matches_the_tables(df, expected):
    assert compare.student_t_quantile(0.975, df) == pytest.approx(expected, abs=1e-6)
    assert compare.student_t_quantile(0.025, df) == pytest.approx(-expected, abs=1e-6)
    assert compare.student_t_cdf(expected, df) == pytest.approx(0.975, abs=1e-7)  # 7-digit tables


def test_mean_ci_is_the_t_interval_of_the_seeds():
    stat = compare.mean_ci([0.2, 0.4, 0.9])
    sem = np.std([0.2, 0.4, 0.9], ddof=1) / math.sqrt(3)
    assert stat.n == 3 and stat.mean == pytest.approx(0.5)
    assert stat.half_width == pytest.approx(4.3026527 * sem, rel=1e-6)
    assert (stat.low, stat.high) == pytest.approx((0.5 - stat.half_width, 0.5 + stat.half_width))
    assert compare.mean_ci([3.0, 3.0]).half_width == 0.0


def test_one_seed_has_no_interval_and_says_so():
    stat = compare.mean_ci([0.7])
    assert stat.n == 1 and stat.mean == 0.7 and math.isnan(stat.half_width)
    assert compare.format_mean_ci(stat, 2) == "0.70 (n=1)"
    assert compare.format_mean_ci(MeanCI(0.5, 0.125, 3), 2) == "0.50 ± 0.12"
    with pytest.raises(ValueError, match="no values"):
        compare.mean_ci([])


def test_cumulative_violations_count_the_episodes_ended_by_each_step():
    logs = RunLogs([evaluation(0, 0.0, 0)], np.array([50, 100, 150]), np.array([2, 0, 3]))
    assert compare.cumulative_violations_at(logs, [0, 49, 50, 120, 150, 400]).tolist() == [0, 0, 2, 2, 5, 5]
    steps, values = compare.violations_curve(logs)
    assert steps.tolist() == [0, 50, 100, 150] and values.tolist() == [0, 2, 2, 5]


def test_curve_rows_carry_each_gate_rules_evaluations():
    best = {**evaluation(1000, 0.5, 0), "gate_alpha": 0.25, "gate_success": 0.6, "agency_cap": 0.5}
    branches = {
        **evaluation(2000, 0.7, 0),
        "gate_success_bc": 0.8,
        "gate_success_model": 0.6,
        "agency_cap": 0.0,
    }
    logs = RunLogs([evaluation(0, 0.4, 1), best, branches], np.array([1000, 2000]), np.array([1, 0]))
    rows = compare.curve_rows("modem_v2", 2, logs)
    gate = ("gate_alpha", "gate_success", "gate_success_bc", "gate_success_model", "agency_cap")
    assert [tuple(r[k] for k in gate) for r in rows] == [
        ("", "", "", "", ""),
        (0.25, 0.6, "", "", 0.5),
        ("", "", 0.8, 0.6, 0.0),
    ]
    assert all(tuple(r) == CURVE_COLUMNS for r in rows)


def test_aggregate_curves_over_seeds():
    same = [
        (np.array([0, 100, 200]), np.array([0.0, 0.5, 1.0])),
        (np.array([0, 100, 200]), np.array([0.0, 0.0, 0.5])),
    ]
    band = compare.aggregate_curves(same, step_function=False)
    assert band.n == 2 and band.steps.tolist() == [0, 100, 200]
    assert band.mean.tolist() == pytest.approx([0.0, 0.25, 0.75])
    half = 12.7062047 * np.std([0.5, 0.0], ddof=1) / math.sqrt(2)
    assert band.high[1] - band.mean[1] == pytest.approx(half, rel=1e-6)
    assert band.low[0] == band.high[0] == 0.0  # no spread, no band

    # different episode ends: the union of steps up to the shortest run; counts hold, evals interpolate
    uneven = [
        (np.array([0, 40, 100]), np.array([0.0, 2.0, 3.0])),
        (np.array([0, 50, 120]), np.array([0.0, 1.0, 1.0])),
    ]
    counts = compare.aggregate_curves(uneven, step_function=True)
    assert counts.steps.tolist() == [0, 40, 50, 100]
    assert counts.mean.tolist() == pytest.approx([0.0, 1.0, 1.5, 2.0])
    linear = compare.aggregate_curves(uneven, step_function=False)
    assert linear.mean[1] == pytest.approx((2.0 + 0.8) / 2)

    single = compare.aggregate_curves(same[:1], step_function=False)
    assert (
        single.n == 1 and np.array_equal(single.low, single.mean) and np.array_equal(single.high, single.mean)
    )


def test_summary_per_method_in_the_order_given():
    rows = [
        {
            "method": "modem_v2",
            "seed": 1,
            "success": 0.5,
            "violations_train": 1,
            "violations_eval": 0,
            "minutes": 2.0,
        },
        {
            "method": "bc",
            "seed": 1,
            "success": 0.0,
            "violations_train": 6,
            "violations_eval": 4,
            "minutes": "",
        },
        {
            "method": "modem_v2",
            "seed": 2,
            "success": 1.0,
            "violations_train": 3,
            "violations_eval": 2,
            "minutes": 4.0,
        },
    ]
    v2, bc = compare.summarize(rows)
    assert (v2.method, v2.seeds, bc.method, bc.seeds) == ("modem_v2", (1, 2), "bc", (1,))
    assert v2.success.mean == 0.75 and v2.violations_train.mean == 2.0 and v2.minutes.mean == 3.0
    assert bc.success.n == 1 and bc.minutes is None  # a run without timing gives no timing mean


# ---------------------------------------------------------------------------------------------
# writers
# ---------------------------------------------------------------------------------------------


def test_outputs_from_the_runs_files(synthetic_comparison):
    out = synthetic_comparison
    command = "lerobot-modem-compare --scale tiny --methods modem_v2,bc --seeds 1,2"
    results_csv, curves_csv, markdown, plot = compare.write_outputs(
        TINY, [("modem_v2", 1), ("modem_v2", 2), ("bc", 1), ("bc", 2)], out, command
    )

    rows = read_csv(results_csv)
    assert tuple(rows[0]) == RESULT_COLUMNS
    assert [(r["method"], r["seed"]) for r in rows] == [
        ("modem_v2", "1"),
        ("modem_v2", "2"),
        ("bc", "1"),
        ("bc", "2"),
    ]
    bc1 = rows[2]
    assert (bc1["task"], bc1["obs"], bc1["scale"]) == ("modem_planar_push", "pixels", "tiny")
    assert float(bc1["success"]) == 0.0 and float(rows[1]["success_official"]) == 0.5
    assert bc1["violations_train"] == "6" and bc1["violations_eval"] == "4" and bc1["env_steps"] == "150"
    assert bc1["train_episodes"] == "3" and bc1["eval_episodes"] == "2" and float(bc1["minutes"]) == 1.5
    assert float(bc1["success_after_bc"]) == 0.0

    curves = read_csv(curves_csv)
    assert tuple(curves[0]) == CURVE_COLUMNS and len(curves) == 8
    final = [c for c in curves if c["method"] == "bc" and c["seed"] == "1" and c["env_step"] == "150"][0]
    assert final["violations_train_cumulative"] == "6" and float(final["success"]) == 0.0
    start = [c for c in curves if c["method"] == "bc" and c["seed"] == "1" and c["env_step"] == "0"][0]
    assert start["violations_train_cumulative"] == "0"

    text = markdown.read_text()
    assert command in text
    half = 12.7062047 * np.std([0.5, 1.0], ddof=1) / math.sqrt(2)
    assert (
        f"| MoDem-V2 (`modem_v2`) | 1,2 | 0.75 ± {half:.2f} | 1.0 ± 0.0 | 1.0 ± {12.7062047 * 1.0:.1f} |"
        in text
    )
    assert "| BC (`bc`) | 1,2 | 0.25 ±" in text
    assert '"name": "tiny"' in text  # the scale's numbers travel with the table
    assert plot.exists() and plot.stat().st_size > 10_000


def test_one_seed_table_and_a_log_without_the_official_criterion(tmp_path):
    out = tmp_path / "cmp"
    evals = [{k: v for k, v in evaluation(150, 0.5, 1).items()}]
    write_run(compare.run_dir_of(out, "modem_v2", 3), evals, [1, 0, 2], done=done_marker(minutes=0.25))
    results_csv, _, markdown, _ = compare.write_outputs(TINY, [("modem_v2", 3)], out, "cmd")
    (row,) = read_csv(results_csv)
    assert row["success_official"] == "" and row["success_after_bc"] == ""  # no step-0 eval in this log
    assert (
        "| MoDem-V2 (`modem_v2`) | 3 | 0.50 (n=1) | 3.0 (n=1) | 1.0 (n=1) | 0.2 (n=1) |"
        in markdown.read_text()
    )


# ---------------------------------------------------------------------------------------------
# scales and run configs
# ---------------------------------------------------------------------------------------------


def test_named_scales_and_their_run_configs(tmp_path):
    assert {"tiny", "cpu_state", "cpu_pixels64", "safety_incline"} <= set(SCALES)
    assert SCALES["cpu_state"].obs_type == "state" and SCALES["safety_incline"].task == "modem_incline_push"
    scale = SCALES["cpu_pixels64"]
    cfg = compare.online_config(scale, "modem_v2", 2, tmp_path / "run", resume=False)
    assert (cfg.seed, cfg.total_steps, cfg.bc_steps, cfg.batch_size) == (
        2,
        scale.total_steps,
        scale.bc_steps,
        scale.batch_size,
    )
    assert (cfg.eval.freq, cfg.eval.episodes, cfg.save_freq) == (
        scale.eval_freq,
        scale.eval_episodes,
        scale.eval_freq,
    )
    assert (cfg.demos.num_episodes, cfg.demos.fraction_steps) == (scale.num_demos, scale.demo_fraction_steps)
    assert (cfg.env.type, cfg.env.image_size, cfg.env.obs_type) == (
        "modem_planar_push",
        scale.image_size,
        "pixels",
    )
    assert cfg.policy.method == "modem_v2" and cfg.policy.device == "cpu"
    for name, value in scale.policy_overrides.items():
        assert getattr(cfg.policy, name) == value
    assert cfg.replay.on_disk and cfg.output_dir == tmp_path / "run" and not cfg.resume
    # the next-latent reward variant differs from the committed scale in that field alone
    variant = SCALES["cpu_pixels64_next_reward"]
    assert variant.policy_overrides == {**scale.policy_overrides, "reward_input": "next_latent"}
    cfg = compare.online_config(variant, "modem_v2", 2, tmp_path / "variant", resume=False)
    assert cfg.policy.reward_input == "next_latent"
    # and the bf16-update variant in the update's dtype alone
    variant = SCALES["cpu_pixels64_bf16"]
    assert variant.policy_overrides == {**scale.policy_overrides, "update_dtype": "bfloat16"}
    state = SCALES["cpu_state"].policy_overrides
    assert SCALES["cpu_state_bf16"].policy_overrides == {**state, "update_dtype": "bfloat16"}
    assert (
        compare.online_config(variant, "modem_v2", 2, tmp_path / "bf16", resume=False).policy.update_dtype
        == "bfloat16"
    )


def test_the_branch_gate_scale_differs_from_the_ramp_scale_in_its_gate_and_its_8k_version_extends_it(
    tmp_path,
):
    ramp, short = SCALES["cpu_state_bf16_value_floor_ramp"], SCALES["cpu_state_bf16_returns_branch_gate"]
    assert short.policy_overrides == {**ramp.policy_overrides, "agency_gate_rule": "branches"}
    assert (
        compare.online_config(short, "modem_v2", 2, tmp_path / "r", resume=False).policy.agency_gate_rule
        == "branches"
    )
    long = SCALES["cpu_state_bf16_returns_branch_gate_8k"]
    # the same numbers but total_steps: run in the same --output-dir it continues the 4k runs
    assert long.fingerprint() == short.fingerprint() and (short.total_steps, long.total_steps) == (4000, 8000)
    pixels = SCALES["cpu_pixels64_bf16_returns"].policy_overrides
    assert SCALES["cpu_pixels64_bf16_returns_branch_gate"].policy_overrides == {
        **pixels,
        "agency_gate_rule": "branches",
    }


def test_scale_ensemble_size_applies_to_the_ensemble_methods_only():
    scale = SCALES["cpu_pixels64"]
    assert scale.ensemble_size == 4  # CPU_REALTIME's
    assert scale.policy_config("modem_v2").ensemble_size == 4
    assert scale.policy_config("ensemble").ensemble_size == 4
    assert scale.policy_config("modem_v1").ensemble_size == 2  # one learned pair: the method itself
    assert scale.policy_config("bc").use_planner is False
    penalty = compare.online_config(SCALES["safety_incline"], "modem_v1_torque_penalty", 1, Path("x"), False)
    assert penalty.policy.torque_penalty == pytest.approx(0.01) and penalty.env.torque_penalty == 0.0


def test_scale_refuses_preset_flags_and_unknown_fields():
    base = {k: v for k, v in TINY.as_dict().items() if k not in ("policy_overrides", "default_methods")}
    with pytest.raises(ValueError, match="may not set \\['sampling'\\]"):
        Scale(**{**base, "policy_overrides": {"sampling": "gaussian"}})
    with pytest.raises(ValueError, match="not ModemV2Config fields"):
        Scale(**{**base, "policy_overrides": {"mlp_width": 3}})
    with pytest.raises(ValueError, match="not an env type"):
        Scale(**{**base, "task": "modem_nothing"})
    with pytest.raises(ValueError, match="method_overrides key 'modem_v3' is not a method preset"):
        Scale(**{**base, "method_overrides": {"modem_v3": {"horizon": 3}}})
    with pytest.raises(ValueError, match="method_overrides\\['modem_v1'\\] may not set \\['use_planner'\\]"):
        Scale(**{**base, "method_overrides": {"modem_v1": {"use_planner": False}}})
    with pytest.raises(
        ValueError, match="method_overrides\\['bc'\\] \\['mlp_width'\\] are not ModemV2Config"
    ):
        Scale(**{**base, "method_overrides": {"bc": {"mlp_width": 3}}})


def test_the_incline_safety_scale_compares_against_modem_as_its_earlier_runs_explored():
    scale = SCALES["safety_incline_state"]
    v2, v1 = scale.policy_config("modem_v2"), scale.policy_config("modem_v1")
    assert (v2.exploration, v2.exploration_std, v2.bc_noise_std) == ("planned_mean", 0.01, 0.01)
    assert v2.model_branch_first_action == "bc_actor"
    assert (v1.exploration, v1.exploration_std, v1.bc_noise_std) == ("sampled_elite", 0.1, 0.03)
    assert scale.policy_config("modem_v1_torque_penalty").exploration == "sampled_elite"
    cost = SCALES["safety_incline_state_cost"]  # measured before: every method as MoDem above
    for method in ("modem_v2", "modem_v1"):
        cfg = cost.policy_config(method)
        assert (cfg.exploration, cfg.bc_noise_std, cfg.violation_penalty) == ("sampled_elite", 0.03, 1.0)
        assert cfg.model_branch_first_action == "learned_actors"


def test_method_overrides_set_one_methods_fields_over_the_shared_ones(tmp_path):
    shared = {**TINY.policy_overrides, "exploration": "planned_mean", "exploration_std": 0.03}
    scale = dataclasses.replace(
        TINY,
        policy_overrides=shared,
        method_overrides={"modem_v1": {"exploration": "sampled_elite", "exploration_std": 0.1}},
    )
    v1, v2 = scale.policy_config("modem_v1"), scale.policy_config("modem_v2")
    assert (v1.exploration, v1.exploration_std) == ("sampled_elite", pytest.approx(0.1))
    assert (v2.exploration, v2.exploration_std) == ("planned_mean", pytest.approx(0.03))
    assert v1.horizon == v2.horizon == TINY.policy_overrides["horizon"]  # the shared fields stay
    assert compare.online_config(scale, "modem_v1", 1, tmp_path, False).policy.exploration == "sampled_elite"
    # another override is another experiment; none at all is what the runs before the field had
    assert scale.fingerprint() != TINY.fingerprint()
    assert "method_overrides" not in TINY.fingerprint()


# ---------------------------------------------------------------------------------------------
# resumption (a fake engine: only the files it writes matter here)
# ---------------------------------------------------------------------------------------------


def test_run_status(tmp_path):
    run = tmp_path / "run"
    assert compare.run_status(run, TINY) == "fresh"
    write_run(run, [evaluation(0, 0.0, 0), evaluation(100, 0.5, 0)], [0, 0], checkpoint=False)
    assert compare.run_status(run, TINY) == "fresh"  # nothing to continue from
    (run / "checkpoints" / "last").mkdir(parents=True)
    assert compare.run_status(run, TINY) == "resume"
    write_run(run, [evaluation(0, 0.0, 0), evaluation(150, 0.5, 0)], [0, 0, 0], done=done_marker())
    assert compare.run_status(run, TINY) == "finished"
    longer = Scale(**{**TINY.as_dict(), "total_steps": 300, "default_methods": ("bc",)})
    assert compare.run_status(run, longer) == "resume"  # extended: continue the finished run
    other = Scale(**{**TINY.as_dict(), "batch_size": 16})
    with pytest.raises(CompareError, match="another configuration.*batch_size"):
        compare.run_status(run, other)
    shorter = Scale(**{**TINY.as_dict(), "total_steps": 100})
    with pytest.raises(CompareError, match="run to 150 env steps, more than the 100 of scale 'tiny'"):
        compare.run_status(run, shorter)


@pytest.mark.parametrize(
    "name, value",
    [
        ("method_overrides", {"modem_v1": {"exploration_std": 0.2}}),
        ("utd_ratio", 2),
        ("gate_episodes", 4),
        ("bc_draws", 4),
    ],
)
def test_a_run_finished_before_a_field_existed_still_matches(tmp_path, name, value):
    run = tmp_path / "run"
    before = done_marker()
    del before["scale_config"][name]
    write_run(run, [evaluation(0, 0.0, 0), evaluation(150, 0.5, 0)], [0, 0, 0], done=before)
    assert compare.run_status(run, TINY) == "finished"
    other = dataclasses.replace(TINY, **{name: value})
    with pytest.raises(CompareError, match=f"another configuration.*{name}"):
        compare.run_status(run, other)


def test_a_run_of_other_task_models_is_refused(tmp_path):
    """The scale's numbers do not name the geometry (the incline's walls were lowered once): a
    finished run keeps the digest of the MJCF files it ran with, and another digest is refused."""
    run = tmp_path / "run"
    same = {**done_marker(), "task_assets": compare.task_assets_digest()}
    write_run(run, [evaluation(0, 0.0, 0), evaluation(150, 0.5, 0)], [0, 0, 0], done=same)
    assert compare.run_status(run, TINY) == "finished"
    write_run(
        run,
        [evaluation(0, 0.0, 0), evaluation(150, 0.5, 0)],
        [0, 0, 0],
        done={**same, "task_assets": "0" * 64},
    )
    with pytest.raises(CompareError, match="other simulated task models"):
        compare.run_status(run, TINY)


class FakeEngine:
    """Records each train() call and writes the files a finished run has."""

    def __init__(self) -> None:
        self.calls: list[tuple[str, int, bool, bool]] = []

    def __call__(self, cfg) -> dict:
        existed = cfg.output_dir.exists()
        self.calls.append((cfg.policy.method, cfg.seed, cfg.resume, existed))
        evals = [evaluation(0, 0.0, 0), evaluation(cfg.total_steps, 0.5, 1)]
        write_run(cfg.output_dir, evals, [1, 0, 1])
        return {"state": "not read by the comparison"}


def test_runs_are_skipped_continued_or_restarted(tmp_path, monkeypatch):
    fake = FakeEngine()
    monkeypatch.setattr(compare.engine, "train", fake)
    out = tmp_path / "cmp"
    # bc seed 1: stopped before its first checkpoint -> deleted and started over
    stale = write_run(compare.run_dir_of(out, "bc", 1), [evaluation(0, 0.0, 0)], [], checkpoint=False)
    (stale / "stale_file").write_text("")
    # bc seed 2: stopped after a checkpoint -> continued
    write_run(compare.run_dir_of(out, "bc", 2), [evaluation(0, 0.0, 0), evaluation(100, 0.0, 0)], [0, 0])
    outputs = compare.run_comparison(TINY, ["modem_v2", "bc"], [1, 2], out, "cmd")
    assert fake.calls == [
        ("modem_v2", 1, False, False), ("modem_v2", 2, False, False), ("bc", 1, False, False), ("bc", 2, True, True),
    ]  # fmt: skip
    assert not (stale / "stale_file").exists()
    assert set(outputs.statuses.values()) == {"fresh", "resume"}
    done = json.loads((compare.run_dir_of(out, "bc", 2) / "done.json").read_text())
    assert done["final_env_step"] == 150 and done["scale_config"]["name"] == "tiny" and done["minutes"] >= 0
    assert done["task_assets"] == compare.task_assets_digest()
    assert len(read_csv(outputs.results_csv)) == 4

    fake.calls.clear()
    outputs = compare.run_comparison(TINY, ["modem_v2", "bc"], [1, 2], out, "cmd")
    assert fake.calls == [] and set(outputs.statuses.values()) == {"finished"}


def test_report_only_tables_the_finished_runs_and_trains_nothing(tmp_path, monkeypatch, capsys):
    monkeypatch.setattr(compare.engine, "train", pytest.fail)
    out = tmp_path / "cmp"
    for seed in (1, 2):
        write_run(compare.run_dir_of(out, "modem_v2", seed), [evaluation(0, 0.2, 0), evaluation(150, 0.6, 0)], [0, 1],
                  done=done_marker(minutes=1.0))  # fmt: skip
    write_run(
        compare.run_dir_of(out, "bc", 1), [evaluation(0, 0.2, 0), evaluation(100, 0.2, 0)], [0]
    )  # stopped
    argv = [
        "--scale",
        "tiny",
        "--methods",
        "modem_v2,bc",
        "--seeds",
        "1,2",
        "--output-dir",
        str(out),
        "--report-only",
    ]
    compare.main(argv)
    rows = read_csv(out / "results.csv")
    assert [(r["method"], r["seed"]) for r in rows] == [("modem_v2", "1"), ("modem_v2", "2")]
    printed = capsys.readouterr().out
    assert "left out of the report: bc seed 1 (resume), bc seed 2 (fresh)" in printed


def test_report_only_without_a_finished_run_is_one_error_line(tmp_path, monkeypatch, capsys):
    monkeypatch.setattr(compare.engine, "train", pytest.fail)
    argv = [
        "--scale",
        "tiny",
        "--methods",
        "bc",
        "--seeds",
        "1",
        "--output-dir",
        str(tmp_path),
        "--report-only",
    ]
    with pytest.raises(SystemExit) as exit_info:
        compare.main(argv)
    assert exit_info.value.code == 1
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "no finished run" in err and "Traceback" not in err


# ---------------------------------------------------------------------------------------------
# command line
# ---------------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "argv, flag, valid",
    [
        (
            ["--scale", "huge"],
            "--scale: unknown scale 'huge'",
            ", ".join(SCALES),  # every named scale, in order
        ),
        ([], "--scale: not given", "tiny"),
        (
            ["--scale", "tiny", "--methods", "modem_v2,modem_v3"],
            "--methods: unknown method(s) modem_v3",
            "modem_v1",
        ),
        (["--scale", "tiny", "--seeds", "1,two"], "--seeds: expected comma-separated integers", "1,2,3"),
    ],
)
def test_bad_flags_give_one_line_and_exit_code_2(argv, flag, valid, capsys, monkeypatch):
    monkeypatch.setattr(compare.engine, "train", pytest.fail)  # nothing may run
    with pytest.raises(SystemExit) as exit_info:
        compare.main(argv)
    assert exit_info.value.code == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and flag in err and valid in err and "Traceback" not in err


def test_list_scales(capsys):
    compare.main(["--list-scales"])
    listing = capsys.readouterr().out
    for name in SCALES:
        assert name in listing
    incline = SCALES["safety_incline"]
    assert (
        f"modem_incline_push (pixels {incline.image_size}px), {incline.total_steps} steps, "
        f"eval every {incline.eval_freq} x {incline.eval_episodes} episodes"
    ) in listing


# ---------------------------------------------------------------------------------------------
# end to end: the tiny scale through the real engine
# ---------------------------------------------------------------------------------------------


@pytest.mark.slow
def test_tiny_comparison_end_to_end(tiny_comparison, monkeypatch, capsys):
    out, argv = tiny_comparison  # compare.main(argv), once per session (tests/conftest.py)

    rows = read_csv(out / "results.csv")
    assert tuple(rows[0]) == RESULT_COLUMNS
    assert [(r["method"], r["seed"], r["env_steps"]) for r in rows] == [
        ("modem_v2", "1", "150"),
        ("bc", "1", "150"),
    ]
    for row in rows:
        assert 0.0 <= float(row["success"]) <= 1.0 and int(row["violations_train"]) >= 0
        assert row["train_episodes"] == "3" and row["eval_episodes"] == str(TINY.eval_episodes)
        assert float(row["minutes"]) > 0
    curves = read_csv(out / "curves.csv")
    assert [(c["method"], c["env_step"]) for c in curves] == [
        ("modem_v2", "0"),
        ("modem_v2", "150"),
        ("bc", "0"),
        ("bc", "150"),
    ]
    assert [c["planner"] for c in curves] == ["actor", "plan", "actor", "actor"]  # bc never plans
    assert (out / "comparison.png").stat().st_size > 10_000
    text = (out / "results.md").read_text()
    assert "lerobot-modem-compare --scale tiny --methods modem_v2,bc --seeds 1 --output-dir" in text
    assert "(n=1)" in text
    for method in ("modem_v2", "bc"):
        assert (compare.run_dir_of(out, method, 1) / "done.json").exists()

    # the same command again: every run is finished, the engine is not called, outputs are rewritten
    def no_training(cfg):
        raise AssertionError(f"train() called again for {cfg.output_dir}")

    monkeypatch.setattr(compare.engine, "train", no_training)
    (out / "results.csv").unlink()
    capsys.readouterr()
    compare.main(argv)
    assert read_csv(out / "results.csv") == rows
    assert "modem_v2 seed 1: finished" in capsys.readouterr().out


def test_gate_episodes_reach_the_engine_and_name_another_experiment(tmp_path):
    scale = dataclasses.replace(TINY, gate_episodes=5)
    assert compare.online_config(scale, "modem_v2", 1, tmp_path, False).eval.gate_episode_count == 5
    default = compare.online_config(TINY, "modem_v2", 1, tmp_path, False).eval
    assert default.gate_episodes is None and default.gate_episode_count == TINY.eval_episodes
    assert scale.fingerprint() != TINY.fingerprint() and "gate_episodes" not in TINY.fingerprint()
    for bad in (0, 2.5, True):
        with pytest.raises(ValueError, match="gate_episodes must be None or an int >= 1"):
            dataclasses.replace(TINY, gate_episodes=bad)


def test_bc_draws_reach_the_engine_and_name_another_experiment(tmp_path):
    scale = dataclasses.replace(TINY, bc_draws=4)
    for method in ("modem_v2", "bc"):  # every method of the scale chooses among the same draws
        assert compare.online_config(scale, method, 1, tmp_path, False).bc_draws == 4
    assert compare.online_config(TINY, "modem_v2", 1, tmp_path, False).bc_draws == 1
    assert scale.fingerprint() != TINY.fingerprint() and "bc_draws" not in TINY.fingerprint()
    for bad in (0, 2.5, True):
        with pytest.raises(ValueError, match="bc_draws must be an int >= 1"):
            dataclasses.replace(TINY, bc_draws=bad)


def test_utd_ratio_reaches_the_engine_and_names_another_experiment(tmp_path):
    scale = dataclasses.replace(TINY, utd_ratio=2)
    assert compare.online_config(scale, "modem_v2", 1, tmp_path, False).utd_ratio == 2
    assert compare.online_config(TINY, "modem_v2", 1, tmp_path, False).utd_ratio == 1
    # UTD 2 is another experiment; UTD 1 is what the runs before the field had
    assert scale.fingerprint() != TINY.fingerprint()
    assert "utd_ratio" not in TINY.fingerprint()
    for bad in (0, 1.5):
        with pytest.raises(ValueError, match="utd_ratio must be an int >= 1"):
            dataclasses.replace(TINY, utd_ratio=bad)


def test_the_lcb_scale_is_the_8k_branch_gate_scale_with_a_pessimistic_bc_branch(tmp_path):
    gate, lcb = (
        SCALES["cpu_state_bf16_returns_branch_gate_8k"],
        SCALES["cpu_state_bf16_returns_branch_gate_lcb"],
    )
    assert lcb.policy_overrides == {**gate.policy_overrides, "bc_branch_value_std_weight": -3.0}
    assert lcb.total_steps == gate.total_steps == 8000 and lcb.fingerprint() != gate.fingerprint()
    policy = compare.online_config(lcb, "modem_v2", 2, tmp_path / "r", resume=False).policy
    assert policy.bc_branch_value_std_weight == -3.0 and policy.agency_gate_rule == "branches"
