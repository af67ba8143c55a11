"""Does this device compute bfloat16 natively? (`planner_dtype="auto"`, `scripts/bench_planner.py`)

bf16 matmuls are fast only where the hardware has bf16 dot products: CUDA GPUs of compute
capability >= 8.0, and x86 CPUs with AVX512-BF16 or AMX-BF16. Elsewhere PyTorch emulates them:
on an AVX2-only CPU a bf16 matmul runs at ~1 GFLOP/s against ~167 GFLOP/s in float32, so a
bf16 planner is ~100x slower there. Detection is done once per process (cached).

On CPU the flags come from /proc/cpuinfo (without it, e.g. macOS or Windows, bf16 counts as not
native: nothing proves it). The emulation switches are honoured: `ONEDNN_MAX_CPU_ISA` (oneDNN's
ISA cap; native only when it allows AVX512_CORE_BF16 or an AMX level) and
`ATEN_CPU_CAPABILITY` (`avx2` or `default`: PyTorch's kernels without AVX-512).
"""

from __future__ import annotations

import functools
import os
from collections.abc import Mapping
from pathlib import Path

import torch

CPUINFO = Path("/proc/cpuinfo")
MATMUL_FLAGS = ("avx2", "avx512f", "avx512_bf16", "amx_bf16")
"""The /proc/cpuinfo flags that decide the matmul dtypes' speed (reported by `cpu_features`)."""
BF16_FLAGS = ("avx512_bf16", "amx_bf16")

# oneDNN's ONEDNN_MAX_CPU_ISA levels that include bf16 dot products (AVX512_CORE_BF16 and up;
# AVX10_1_512 is an alias of AVX512_CORE_FP16, above BF16); ALL and DEFAULT cap nothing.
_ISA_WITH_BF16 = {
    "AVX512_CORE_BF16",
    "AVX512_CORE_FP16",
    "AVX10_1_512",
    "AVX512_CORE_AMX",
    "AVX512_CORE_AMX_FP16",
    "AVX10_1_512_AMX",
    "AVX10_1_512_AMX_FP16",
    "AVX10_2_512",
    "AVX10_2_512_AMX_2",
    "ALL",
    "DEFAULT",
}
_ISA_WITHOUT_BF16 = {
    "SSE41",
    "AVX",
    "AVX2",
    "AVX2_VNNI",
    "AVX2_VNNI_2",
    "AVX512_CORE",
    "AVX512_CORE_VNNI",
}
# ATEN_CPU_CAPABILITY values that keep PyTorch's kernels off AVX-512.
_ATEN_WITHOUT_BF16 = {"default", "avx2"}


def cpuinfo_flags(text: str) -> set[str]:
    """The x86 feature flags of a /proc/cpuinfo text (the union of its `flags` lines)."""
    flags: set[str] = set()
    for line in text.splitlines():
        key, sep, value = line.partition(":")
        if sep and key.strip() == "flags":
            flags.update(value.split())
    return flags


def cpu_bf16_verdict(flags: set[str] | None, env: Mapping[str, str]) -> tuple[bool, str]:
    """(native, why) for CPU bf16, from the cpuinfo flags (None: no /proc/cpuinfo) and the
    environment (the emulation switches `ONEDNN_MAX_CPU_ISA` and `ATEN_CPU_CAPABILITY`)."""
    if flags is None:
        return False, f"no {CPUINFO} to prove native bf16 (avx512_bf16/amx_bf16)"
    found = [f for f in BF16_FLAGS if f in flags]
    if not found:
        return False, "this CPU has no native bf16 (no avx512_bf16/amx_bf16)"
    isa = env.get("ONEDNN_MAX_CPU_ISA", "").strip().upper()
    if isa and isa not in _ISA_WITH_BF16:
        known = "" if isa in _ISA_WITHOUT_BF16 else " (not a level known to include bf16)"
        return False, f"ONEDNN_MAX_CPU_ISA={isa}{known} caps oneDNN below AVX512_CORE_BF16"
    aten = env.get("ATEN_CPU_CAPABILITY", "").strip().lower()
    if aten in _ATEN_WITHOUT_BF16:
        return False, f"ATEN_CPU_CAPABILITY={aten} keeps PyTorch's CPU kernels off AVX-512"
    return True, f"this CPU has native bf16 ({'/'.join(found)})"


def _read_cpuinfo() -> str | None:
    try:
        return CPUINFO.read_text()
    except OSError:
        return None


@functools.cache
def cpu_features() -> dict[str, object]:
    """This process's CPU, once: the matmul-relevant cpuinfo flags (`avx2`, `avx512f`,
    `avx512_bf16`, `amx_bf16`: bools, or None where /proc/cpuinfo is missing), PyTorch's CPU
    capability (`torch_cpu_capability`), the emulation env vars, and the bf16 verdict
    (`bf16_native`, `bf16_reason`)."""
    text = _read_cpuinfo()
    flags = None if text is None else cpuinfo_flags(text)
    native, reason = cpu_bf16_verdict(flags, os.environ)
    return {
        **{f: None if flags is None else f in flags for f in MATMUL_FLAGS},
        "torch_cpu_capability": torch.backends.cpu.get_cpu_capability(),
        "onednn_max_cpu_isa": os.environ.get("ONEDNN_MAX_CPU_ISA"),
        "aten_cpu_capability": os.environ.get("ATEN_CPU_CAPABILITY"),
        "bf16_native": native,
        "bf16_reason": reason,
    }


@functools.cache
def _cuda_bf16(index: int) -> tuple[bool, str]:
    with torch.cuda.device(index):
        try:
            native = torch.cuda.is_bf16_supported(including_emulation=False)
        except TypeError:  # PyTorch < 2.3: no emulation fallback to exclude
            native = torch.cuda.is_bf16_supported()
    name = torch.cuda.get_device_name(index)
    return native, f"{name} {'has' if native else 'has no'} native bf16"


def bf16_support(device: torch.device | str) -> tuple[bool, str]:
    """(native, why): does `device` compute bf16 natively? Cached per device."""
    device = torch.device(device)
    if device.type == "cpu":
        features = cpu_features()
        return bool(features["bf16_native"]), str(features["bf16_reason"])
    if device.type == "cuda":
        if not torch.cuda.is_available():
            return False, "CUDA is not available"
        return _cuda_bf16(torch.cuda.current_device() if device.index is None else device.index)
    return False, f"native bf16 is not detected on {device.type} devices"


def bf16_native(device: torch.device | str) -> bool:
    """True where `device` computes bf16 natively (CUDA: compute capability >= 8.0; CPU:
    avx512_bf16 or amx_bf16, not capped by ONEDNN_MAX_CPU_ISA / ATEN_CPU_CAPABILITY)."""
    return bf16_support(device)[0]
