"""bf16 detection from faked /proc/cpuinfo texts and env vars (never this machine's CPU)."""

import pytest
import torch

from lerobot_modem.utils import cpu
from lerobot_modem.utils.cpu import bf16_native, bf16_support

REAL_BF16_SUPPORT = bf16_support  # bound at import, before tests/conftest.py patches it per test

AVX2 = (
    "processor\t: 0\nflags\t\t: fpu sse2 avx avx2 fma\n\nprocessor\t: 1\nflags\t\t: fpu sse2 avx avx2 fma\n"
)
AVX512 = "flags\t\t: avx avx2 avx512f avx512bw avx512_vnni\n"
SPR = "flags\t\t: avx2 avx512f avx512_bf16 avx512_vnni amx_bf16 amx_tile amx_int8\n"
COOPER_LAKE = "flags\t\t: avx2 avx512f avx512_bf16\n"
ARM = "processor\t: 0\nFeatures\t: fp asimd bf16 sve\n"


@pytest.fixture(autouse=True)
def real_detection(monkeypatch):
    """The detection itself, not the float32 pin of tests/conftest.py."""
    monkeypatch.setattr(cpu, "bf16_support", REAL_BF16_SUPPORT)


def test_cpuinfo_flags_are_the_union_of_the_flags_lines():
    assert {"avx2", "fma"} <= cpu.cpuinfo_flags(AVX2)
    assert "avx512_bf16" not in cpu.cpuinfo_flags(AVX2)
    assert cpu.cpuinfo_flags(ARM) == set()  # only x86 `flags` lines count


@pytest.mark.parametrize("text", [AVX2, AVX512, ARM, ""])
def test_no_bf16_flag_is_not_native(text):
    native, reason = cpu.cpu_bf16_verdict(cpu.cpuinfo_flags(text), {})
    assert not native and "no avx512_bf16/amx_bf16" in reason


@pytest.mark.parametrize("text, found", [(SPR, "avx512_bf16/amx_bf16"), (COOPER_LAKE, "avx512_bf16")])
def test_bf16_flags_are_native(text, found):
    native, reason = cpu.cpu_bf16_verdict(cpu.cpuinfo_flags(text), {})
    assert native and found in reason


def test_without_proc_cpuinfo_bf16_is_not_proven():
    native, reason = cpu.cpu_bf16_verdict(None, {})
    assert not native and "/proc/cpuinfo" in reason


@pytest.mark.parametrize(
    "isa, native",
    [
        ("AVX2", False),
        ("avx512_core", False),
        ("AVX512_CORE_VNNI", False),
        ("AVX512_CORE_BF16", True),
        ("AVX512_CORE_AMX", True),
        ("ALL", True),
        ("DEFAULT", True),
        ("", True),
        ("BOGUS", False),
    ],
)
def test_onednn_isa_cap_is_honoured(isa, native):
    got, reason = cpu.cpu_bf16_verdict(cpu.cpuinfo_flags(SPR), {"ONEDNN_MAX_CPU_ISA": isa})
    assert got is native
    if not native:
        assert "ONEDNN_MAX_CPU_ISA" in reason


@pytest.mark.parametrize(
    "cap, native", [("avx2", False), ("default", False), ("AVX2", False), ("avx512", True)]
)
def test_aten_cpu_capability_is_honoured(cap, native):
    got, reason = cpu.cpu_bf16_verdict(cpu.cpuinfo_flags(SPR), {"ATEN_CPU_CAPABILITY": cap})
    assert got is native
    if not native:
        assert "ATEN_CPU_CAPABILITY" in reason


def test_emulation_caps_never_make_a_cpu_native():
    env = {"ONEDNN_MAX_CPU_ISA": "ALL", "ATEN_CPU_CAPABILITY": "avx512"}
    assert not cpu.cpu_bf16_verdict(cpu.cpuinfo_flags(AVX2), env)[0]


@pytest.fixture
def fresh_features(monkeypatch):
    """cpu_features() recomputed from a faked cpuinfo text (`set(text)`), its cache cleared after."""
    monkeypatch.delenv("ONEDNN_MAX_CPU_ISA", raising=False)
    monkeypatch.delenv("ATEN_CPU_CAPABILITY", raising=False)
    reads = []

    def fake(text):
        def read():
            reads.append(1)
            return text

        monkeypatch.setattr(cpu, "_read_cpuinfo", read)
        cpu.cpu_features.cache_clear()
        return reads

    yield fake
    cpu.cpu_features.cache_clear()


def test_cpu_features_report_the_matmul_flags_once_per_process(fresh_features):
    reads = fresh_features(SPR)
    features = cpu.cpu_features()
    assert features["avx2"] and features["avx512f"] and features["avx512_bf16"] and features["amx_bf16"]
    assert features["torch_cpu_capability"] == torch.backends.cpu.get_cpu_capability()
    assert features["bf16_native"] and bf16_native("cpu") and bf16_support("cpu")[0]
    cpu.cpu_features()
    assert len(reads) == 1  # cached


def test_cpu_features_honour_the_env_vars(fresh_features, monkeypatch):
    fresh_features(SPR)
    monkeypatch.setenv("ONEDNN_MAX_CPU_ISA", "AVX2")
    features = cpu.cpu_features()
    assert features["amx_bf16"] and not features["bf16_native"] and not bf16_native("cpu")
    assert features["onednn_max_cpu_isa"] == "AVX2"


def test_cpu_features_without_proc_cpuinfo(fresh_features):
    fresh_features(None)
    features = cpu.cpu_features()
    assert features["avx2"] is None and not features["bf16_native"] and not bf16_native("cpu")


def test_avx2_cpu_is_not_native(fresh_features):
    fresh_features(AVX2)
    native, reason = bf16_support(torch.device("cpu"))
    assert not native and reason == "this CPU has no native bf16 (no avx512_bf16/amx_bf16)"


def test_cuda_asks_torch(monkeypatch):
    monkeypatch.setattr(torch.cuda, "is_available", lambda: False)
    assert bf16_support("cuda") == (False, "CUDA is not available")
    cpu._cuda_bf16.cache_clear()
    monkeypatch.setattr(torch.cuda, "is_available", lambda: True)
    monkeypatch.setattr(torch.cuda, "device", lambda index: __import__("contextlib").nullcontext())
    monkeypatch.setattr(torch.cuda, "get_device_name", lambda index: "FakeGPU")
    monkeypatch.setattr(
        torch.cuda, "is_bf16_supported", lambda including_emulation=True: not including_emulation
    )
    try:
        assert bf16_support("cuda:0") == (True, "FakeGPU has native bf16")
    finally:
        cpu._cuda_bf16.cache_clear()


def test_other_devices_are_not_native():
    assert not bf16_native("meta")
