import os

import pytest

# mujoco reads MUJOCO_GL once, at import: set it before any test module imports mujoco.
os.environ.setdefault("MUJOCO_GL", "egl")
os.environ.setdefault("HF_HUB_OFFLINE", "1")


@pytest.fixture(autouse=True)
def _auto_planner_dtype_is_float32(monkeypatch):
    """In-process tests plan in float32 under planner_dtype="auto" (the default) on every
    machine, so their plans do not depend on whether the CPU has native bf16; tests of "auto"
    patch `lerobot_modem.utils.cpu.bf16_support` themselves, tests of bf16 set "bfloat16"."""
    from lerobot_modem.utils import cpu

    monkeypatch.setattr(cpu, "bf16_support", lambda device: (False, "tests: 'auto' plans in float32"))
