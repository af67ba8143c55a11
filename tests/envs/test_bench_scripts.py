"""The benchmark scripts run and end with their machine-readable lines (numbers not asserted)."""

import importlib.util
import re
from pathlib import Path

import pytest

SCRIPTS = Path(__file__).resolve().parents[2] / "scripts"


def load(name):
    spec = importlib.util.spec_from_file_location(name, SCRIPTS / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_bench_experts_prints_success_lines(capsys):
    table = load("bench_experts").main(["--episodes", "1", "--tasks", "planar_push", "incline_push"])
    out = capsys.readouterr().out
    for task in ("planar_push", "incline_push"):
        match = re.search(rf"^expert_success_{task}=([0-9.]+)$", out, re.M)
        assert match and 0.0 <= float(match.group(1)) <= 1.0
        assert float(match.group(1)) == pytest.approx(table[task]["success"], abs=1e-4)


def test_bench_envs_prints_steps_per_second_lines(capsys):
    results = load("bench_envs").main(
        ["--steps", "2", "--tasks", "bin_pick", "--sizes", "32", "64", "--one-camera-px", "32"]
    )
    out = capsys.readouterr().out
    for px in ("32", "64", "32_1cam"):  # bin pick has two cameras: also timed with one
        match = re.search(rf"^steps_per_s_bin_pick_{px}=([0-9.]+)$", out, re.M)
        assert match and float(match.group(1)) > 0.0
    assert results["bin_pick", 32]["cameras"] == 2 and results["bin_pick", "32_1cam"]["cameras"] == 1
    assert "physics" in out and "render" in out and "ik" in out
