"""`utils.memory.keep_freed_memory`: freed large blocks stay in the process (glibc)."""

import os
import platform
import subprocess
import sys

import pytest

# Six 20 MB tensors alive at once, then freed, ten times. The "before" holds glibc's default mmap
# threshold (128 KiB) fixed, so each block is a fresh mapping, unmapped on free, and every round
# faults it in again. (Left dynamic, glibc raises the threshold on the first free and serves the
# blocks from the heap, whose top it then returns or not depending on whether a small allocation
# sits above them: 512 to ~30k faults a round between environments, e.g. inside the full suite.)
PATTERN = """
import ctypes, resource, sys, torch
from lerobot_modem.utils.memory import M_MMAP_THRESHOLD, keep_freed_memory

ctypes.CDLL("libc.so.6").mallopt(M_MMAP_THRESHOLD, 128 << 10)  # glibc's default, held fixed

def faults_per_round():
    def rounds(n):
        for _ in range(n):
            blocks = [torch.ones(5 << 20) for _ in range(6)]
            del blocks
    rounds(2)
    before = resource.getrusage(resource.RUSAGE_SELF).ru_minflt
    rounds(10)
    return (resource.getrusage(resource.RUSAGE_SELF).ru_minflt - before) / 10

default = faults_per_round()
applied = keep_freed_memory()
print(applied, default, faults_per_round(), keep_freed_memory())
"""


def _run(env_extra: dict[str, str]) -> list[str]:
    env = {k: v for k, v in os.environ.items() if not k.startswith("MALLOC_") and k != "GLIBC_TUNABLES"}
    out = subprocess.run(
        [sys.executable, "-c", PATTERN], env={**env, **env_extra}, capture_output=True, text=True, timeout=120
    )
    assert out.returncode == 0, out.stderr[-2000:]
    return out.stdout.split()


@pytest.mark.skipif(platform.system() != "Linux" or platform.libc_ver()[0] != "glibc", reason="glibc only")
def test_freed_blocks_stay_in_the_process_once_applied():
    applied, default, kept, again = _run({})
    assert applied == "True" and again == "True"  # (cached: applied once)
    # ~30k page faults a round before (6 x 20 MB mapped and faulted in again), ~none after
    assert float(default) > 5000 and float(kept) < float(default) / 20, (default, kept)


@pytest.mark.skipif(platform.system() != "Linux", reason="Linux only")
@pytest.mark.parametrize(
    "knob", ["MALLOC_TRIM_THRESHOLD_=1000000", "GLIBC_TUNABLES=glibc.malloc.trim_threshold=1000000"]
)
def test_the_users_own_malloc_settings_win(knob):
    key, value = knob.split("=", 1)
    applied, *_ = _run({key: value})
    assert applied == "False"


def test_the_engine_applies_it_at_start(monkeypatch):
    from lerobot_modem.online import engine

    class Applied(Exception):
        pass

    def applied():
        raise Applied

    class Config:  # a config whose validation passes: train() goes on to the thresholds
        def validate(self):
            pass

    monkeypatch.setattr(engine, "keep_freed_memory", applied)
    with pytest.raises(Applied):
        engine.train(Config())
