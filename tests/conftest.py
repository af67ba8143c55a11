import os

import pytest

# mujoco reads MUJOCO_GL once, at import: set it before any test module imports mujoco.
os.environ.setdefault("MUJOCO_GL", "egl")
os.environ.setdefault("HF_HUB_OFFLINE", "1")


def _plan_in_float32(device):
    return False, "tests: 'auto' plans in float32"


@pytest.fixture(autouse=True)
def _auto_planner_dtype_is_float32(monkeypatch):
    """In-process tests plan in float32 under planner_dtype="auto" (the default) on every
    machine, so their plans do not depend on whether the CPU has native bf16; tests of "auto"
    patch `lerobot_modem.utils.cpu.bf16_support` themselves, tests of bf16 set "bfloat16"."""
    from lerobot_modem.utils import cpu

    monkeypatch.setattr(cpu, "bf16_support", _plan_in_float32)


@pytest.fixture(scope="session")
def tiny_comparison(tmp_path_factory):
    """One `lerobot-modem-compare --scale tiny --methods modem_v2,bc --seeds 1` run, made once per
    session: the compare end-to-end test checks its outputs and the scripts that read a run's
    folder (replay_rewards.py) read its modem_v2 run, instead of each making its own (~25 s).

    Returns (output dir, argv). Made in-process under the same float32 planner as the other
    in-process tests, with one torch thread: two CPU cores shared with other processes
    (measured: ~7 s per tiny run instead of 20-37 s with two threads on a busy box)."""
    import torch

    from lerobot_modem.online import compare
    from lerobot_modem.utils import cpu

    out = tmp_path_factory.mktemp("tiny_comparison") / "cmp"
    argv = ["--scale", "tiny", "--methods", "modem_v2,bc", "--seeds", "1", "--output-dir", str(out)]
    threads = torch.get_num_threads()
    with pytest.MonkeyPatch.context() as patch:
        patch.setattr(cpu, "bf16_support", _plan_in_float32)
        torch.set_num_threads(1)
        try:
            compare.main(argv)
        finally:
            torch.set_num_threads(threads)
    return out, argv
