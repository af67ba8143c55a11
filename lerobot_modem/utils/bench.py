"""Timing helpers shared by the benchmarks in scripts/ (they print ratios measured in one run)."""

from __future__ import annotations

import statistics
import time
from collections.abc import Callable

import torch


def median_ms(fn: Callable[[], object], repeats: int, warmup: int = 2, best: bool = False) -> float:
    """Median (or, with `best`, minimum) wall time of `fn` in ms after `warmup` untimed calls.

    The minimum is the least disturbed run: use it when other processes share the cores (as
    timeit does); both sides of a ratio must use the same statistic."""
    for _ in range(warmup):
        fn()
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        fn()
        times.append(time.perf_counter() - start)
    return (min(times) if best else statistics.median(times)) * 1e3


def matmul_gflops(
    dtype: torch.dtype, repeats: int = 10, shapes=((4096, 1024, 1024), (2048, 512, 512))
) -> float:
    """This machine's measured matmul throughput in `dtype` (best over a large and a
    planner-sized shape), in GFLOP/s."""
    best = 0.0
    for m, k, n in shapes:
        a, b = torch.randn(m, k).to(dtype), torch.randn(k, n).to(dtype)
        ms = median_ms(lambda a=a, b=b: a @ b, repeats, best=True)
        best = max(best, 2 * m * k * n / (ms * 1e-3) / 1e9)
    return best


def print_keys(values: dict[str, float | int | str]) -> None:
    """The machine-readable tail of every benchmark: one `key=value` per line."""
    for key, value in values.items():
        print(f"{key}={value:.4g}" if isinstance(value, float) else f"{key}={value}")
