"""The benchmarks run (tiny sizes) and end with the machine-readable keys the issues name.

Only the script and its output format are checked here; the numbers are read from a full run,
never asserted (wall-clock times depend on the machine)."""

import subprocess
import sys
from pathlib import Path

import pytest

pytestmark = pytest.mark.slow
SCRIPTS = Path(__file__).resolve().parents[2] / "scripts"


def keys_of(script: str, *args: str) -> dict[str, float | str]:
    proc = subprocess.run(
        [sys.executable, str(SCRIPTS / script), *args], capture_output=True, text=True, timeout=600
    )
    assert proc.returncode == 0, proc.stderr[-3000:]
    lines = [line for line in proc.stdout.splitlines() if "=" in line and " " not in line]
    return {k: _number_or_text(v) for k, v in (line.split("=", 1) for line in lines)}


def _number_or_text(value: str) -> float | str:
    try:
        return float(value)
    except ValueError:  # e.g. baseline_commit=<commit>
        return value


PLANNER_KEYS = (
    "planner_ms_paper_fp32",
    "planner_ms_cpu_preset_fp32",
    "lerobot_tdmpc_ms",
    "speedup_vs_lerobot_tdmpc",
    "speedup_vs_lerobot_tdmpc_fp32",
    "matmul_efficiency_fp32",
    "fused_kernels",
    "planner_ms_paper_fp32_pytorch_ops",
)
PLANNER_BF16_KEYS = (
    "planner_ms_paper_bf16",
    "speedup_vs_lerobot_tdmpc_bf16",
    "lerobot_tdmpc_ms_bf16_autocast",
    "planner_ms_paper_bf16_no_rescore",
    "bf16_elite_set_unchanged_frac",
    "matmul_efficiency_bf16",
    "bf16_value_max_rel_err",
    "bf16_elite_overlap",
    "planner_ms_paper_bf16_pytorch_ops",
)


def test_bench_planner_prints_its_keys():
    """By default bf16 is timed only where the CPU computes it natively (emulated, it takes
    minutes): its keys are there exactly when cpu_bf16_native=1."""
    keys = keys_of("bench_planner.py", "--smoke")
    assert keys["cpu_bf16_native"] in (0, 1)
    for key in PLANNER_KEYS:
        assert key in keys and keys[key] >= 0, key
    for key in PLANNER_BF16_KEYS:
        assert (key in keys) == bool(keys["cpu_bf16_native"]), key


def test_bench_planner_forced_bf16_prints_the_bf16_keys():
    keys = keys_of("bench_planner.py", "--smoke", "--dtypes", "float32,bfloat16")
    for key in PLANNER_KEYS + PLANNER_BF16_KEYS:
        assert key in keys and keys[key] >= 0, key


def test_bench_update_prints_its_keys():
    keys = keys_of("bench_update.py", "--smoke")
    for stem in (
        "update_ms_modem_v2",
        "update_ms_modem_v1",
        "lerobot_tdmpc_update_ms",
        "speedup_modem_v1_vs_lerobot",
    ):
        assert f"{stem}_32" in keys and keys[f"{stem}_32"] > 0


def test_bench_replay_prints_its_keys(tmp_path):
    keys = keys_of("bench_replay.py", "--smoke", "--dir", str(tmp_path / "replay"))
    for key in (
        "replay_rss_gb_2000",
        "replay_rss_fraction_of_frames",
        "replay_samples_per_s",
        "update_ms",
        "sampling_speedup_over_update",
        "peak_rss_gb_with_update",
    ):
        assert key in keys and keys[key] > 0, key
    # The update's peak includes the replay's RSS; the ratio is computed from the two printed times.
    assert keys["peak_rss_gb_with_update"] >= keys["replay_rss_gb_2000"]
    expected = keys["update_ms"] / keys["replay_sample_ms"]
    assert keys["sampling_speedup_over_update"] == pytest.approx(expected, rel=1e-2)
    assert not (tmp_path / "replay").exists(), "the script removes its replay files"


def test_bench_online_prints_its_keys_and_the_update_against_the_flop_floor():
    keys = keys_of("bench_online.py", "--smoke", "--obs", "pixels")
    for key in ("online_steps_per_s_64", "online_update_ms_per_step_64", "online_plan_ms_per_step_64"):
        assert keys[key] > 0, key
    # the BC encoder's feature cache is timed apart, and the parts with `other` make up the step
    assert keys["online_bc_cache_ms_per_step_64"] > 0
    parts = ("plan", "env", "update", "dataset", "bc_cache", "other")
    total = sum(keys[f"online_{part}_ms_per_step_64"] for part in parts)
    assert total == pytest.approx(1e3 / keys["online_steps_per_s_64"], rel=0.01)
    # The update's counted FLOPs over its measured time, against the matmul peak of the same run.
    assert keys["online_update_gflop_64"] > 0 and keys["matmul_gflops_fp32_64"] > 0
    achieved = keys["online_update_gflop_64"] / (keys["online_update_ms_per_step_64"] * 1e-3)
    assert keys["online_update_gflops_64"] == pytest.approx(achieved, rel=0.02)
    efficiency = keys["online_update_gflops_64"] / keys["matmul_gflops_fp32_64"]
    assert keys["online_update_flop_efficiency_64"] == pytest.approx(efficiency, rel=0.02)
    # update_bf16: the default update_dtype ('auto') as it resolves on this machine, by the CPU's
    # own flags (the tests' conftest fakes bf16_support to float32 in this process, not in the
    # script's)
    from lerobot_modem.policy import ModemV2Config
    from lerobot_modem.utils import cpu

    assert ModemV2Config().update_dtype == "auto"
    assert keys["update_bf16"] == int(bool(cpu.cpu_features()["bf16_native"]))


def test_bench_online_pools_repeated_measurements_by_their_steps_and_time():
    import importlib.util

    spec = importlib.util.spec_from_file_location("bench_online", SCRIPTS / "bench_online.py")
    bench = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(bench)

    def run(steps, per_s, update_ms, gflops):
        split = dict.fromkeys(bench.COLUMNS, 1.0) | {"update": update_ms}
        return {"steps": steps, "steps_per_s": per_s, "ms_per_step": split, "matmul_gflops": gflops}

    pooled = bench.pooled([run(100, 5.0, 100.0, 150.0), run(300, 10.0, 50.0, 170.0)])
    assert pooled["steps"] == 400
    assert pooled["steps_per_s"] == pytest.approx(400 / (100 / 5.0 + 300 / 10.0))  # steps over time
    assert pooled["ms_per_step"]["update"] == pytest.approx((100 * 100.0 + 300 * 50.0) / 400)
    assert pooled["matmul_gflops"] == pytest.approx(160.0)
    proc = subprocess.run(
        [sys.executable, str(SCRIPTS / "bench_online.py"), "--repeats", "0"], capture_output=True, text=True
    )
    assert proc.returncode == 2 and "--repeats: expected >= 1, got 0" in proc.stderr


def test_bench_dataset_write_prints_its_keys_beside_a_baseline():
    keys = keys_of("bench_dataset_write.py", "--smoke", "--baseline", "HEAD")
    for prefix in ("", "baseline_"):
        for key in ("dataset_write_s_first", "dataset_write_s_last", "dataset_write_growth"):
            assert keys[prefix + key] > 0, prefix + key
        assert keys[prefix + "dataset_cache_kb_per_episode"] >= 0
    assert keys["speedup_dataset_write_last"] > 0 and keys["dataset_write_episodes"] == 6
    assert keys["baseline_commit"] == "HEAD"
