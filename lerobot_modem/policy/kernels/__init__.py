"""Fused CPU kernels for the planner and the training crops (planner_ops.cpp), compiled on
first use for this CPU.

The planner's bf16 matmuls run on AMX/AVX512 at a few TFLOP/s, so on CPU the planner is bound by
the elementwise passes around them (eager PyTorch reads and writes every intermediate once per
op). Three kernels each do one pass, in float32 arithmetic whatever the storage dtype:

* `critic_hidden`: the critic's first layer from a precomputed latent part (a @ W_a + zw + b),
  LayerNorm, affine and tanh, stored in the next layer's dtype;
* `elu_dot`: bias and ELU of the last hidden layer and the scalar output layer (a dot product);
* `bias_elu_`: bias and ELU in place after a matmul without bias (float32 or bfloat16 storage):
  PyTorch's addmm first copies the broadcast bias into its output, one more pass.

Two more serve the training path as well (the layers wrap them with PyTorch's backward where
one is needed): `tanh` of float32 or bf16 in float32 arithmetic, rounded once (PyTorch's bf16
values; its own CPU tanh is several times slower), and `shift_crop`, the random-shift crops of a
window's frame stacks cut straight from the stored frames (uint8 read as x / 255) into
channels-last float32 or bf16, in one pass instead of a float32 copy of the window, a converted
copy and a padded buffer: bitwise the values of those passes (uint8 through a table of its 256
values).

On AVX-512 CPUs the rows run on intrinsics (and a bf16-output tanh on a Pade approximant, to 1e-4,
below bf16's resolution); elsewhere on loops the compiler vectorises. Results match PyTorch's ops
to float32 rounding otherwise (tests/policy/test_kernels.py checks both builds).

They record no autograd graph (the crops need none). `available()` is False, and every caller
takes the PyTorch path, when the tensors are not on CPU, when `LEROBOT_MODEM_KERNELS=0`, or when the
compiler is missing or the build fails (a warning says why, once). The build (g++ and ninja, as
`torch.utils.cpp_extension` needs) takes ~15 s once per machine and is cached under the torch
extensions directory, keyed by this CPU's instruction-set flags (the code is built with
-march=native, so a cache shared with another CPU model is never reused).
`python -m lerobot_modem.policy.kernels` builds it ahead of time (`make install` does).
"""

from __future__ import annotations

import contextlib
import hashlib
import logging
import os
import platform
import threading
import time
import types
import warnings
from pathlib import Path

import torch
from torch import Tensor

_SOURCE = Path(__file__).with_name("planner_ops.cpp")
_FLAGS = [
    "-std=c++20",  # (templated lambdas; torch passes c++17 first)
    "-O3",
    "-march=native",
    "-mprefer-vector-width=512",
    "-fno-math-errno",
    "-fno-trapping-math",
    "-fopenmp",
]
_build_lock = threading.Lock()
STALE_BUILD_LOCK_S = 600.0
"""Age after which torch's build lock is taken as left by a dead process (a build takes ~15 s,
a few minutes on a loaded 2-core machine)."""
_state: dict = {}  # "ok": built and loaded, "ops": their handles; "off": disabled() is active


def _cpu_signature() -> str:
    """Instruction-set flags of this CPU (what -march=native compiles for)."""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("flags"):
                return line
    except OSError:
        pass
    return platform.processor() or platform.machine()


def _flags() -> list[str]:
    """-march=native, plus AVX512-BF16 where the CPU has it (gcc 12 calls e.g. Sapphire Rapids
    "rocketlake" and leaves it out): bf16 stores in one instruction. `LEROBOT_MODEM_KERNELS_CFLAGS`
    appends flags (e.g. -mno-avx512f builds the portable loops: the tests check them so)."""
    extra = ["-mavx512bf16"] if " avx512_bf16" in _cpu_signature() else []
    return _FLAGS + extra + os.environ.get("LEROBOT_MODEM_KERNELS_CFLAGS", "").split()


def _name() -> str:
    digest = hashlib.sha1((_cpu_signature() + " ".join(_flags())).encode()).hexdigest()[:10]
    return f"modem_planner_ops_{digest}"


def clear_stale_build_lock(
    build_dir: Path, stale_after_s: float = STALE_BUILD_LOCK_S, poll_s: float = 0.5
) -> None:
    """Wait while another process builds in `build_dir`; remove its lock if it is older than
    `stale_after_s`. torch's lock is a bare file: a process killed between the build and the
    file's removal leaves it behind, and every later build (each new training run, each test)
    then waits on it forever without a word (seen here: two runs stalled 36 minutes)."""
    lock = build_dir / "lock"
    while True:
        try:
            age = time.time() - lock.stat().st_mtime
        except FileNotFoundError:
            return
        if age > stale_after_s:
            warnings.warn(
                f"lerobot_modem: removing the planner kernels' build lock {lock}, {age:.0f} s old (a build "
                "takes seconds: the process that made it has died)",
                stacklevel=2,
            )
            lock.unlink(missing_ok=True)
            return
        time.sleep(poll_s)


def _build() -> bool:
    if os.environ.get("LEROBOT_MODEM_KERNELS", "1") == "0":
        return False
    if platform.system() != "Linux":
        return False  # built and tested with g++ on Linux only
    try:
        # (its import logs a warning about CUDA_HOME on CPU-only machines: not ours to show)
        quiet = logging.getLogger("torch.utils.cpp_extension")
        level = quiet.level
        quiet.setLevel(logging.ERROR)
        try:
            from torch.utils import cpp_extension
        finally:
            quiet.setLevel(level)

        # The ops link libgomp.so.1, which resolves to the copy torch has already loaded (same
        # soname), so they share torch's OpenMP threads and torch.set_num_threads applies.
        clear_stale_build_lock(Path(cpp_extension._get_build_directory(_name(), False)))
        cpp_extension.load(
            name=_name(),
            sources=[str(_SOURCE)],
            extra_cflags=_flags(),
            extra_ldflags=["-fopenmp"],
            is_python_module=False,
            verbose=False,
        )
        ops = torch.ops.modem_planner
        # the op overloads themselves: each call skips the packet's overload lookup
        _state["ops"] = types.SimpleNamespace(
            critic_hidden=ops.critic_hidden.default,
            elu_dot=ops.elu_dot.default,
            bias_elu_=ops.bias_elu_.default,
            shift_crop=ops.shift_crop.default,
            tanh_out=ops.tanh_out.default,
        )
        return True
    except Exception as err:  # noqa: BLE001 - any build failure means: use the PyTorch path
        lines = str(err).strip().splitlines() or [repr(err)]
        reason = next((line for line in lines if "error" in line.lower()), lines[-1])
        warnings.warn(
            f"lerobot_modem: the fused planner kernels could not be built ({type(err).__name__}: "
            f"{reason.strip()}); planning uses "
            "plain PyTorch ops (the same plans up to rounding, slower on CPU). Set LEROBOT_MODEM_KERNELS=0 to "
            "skip the build.",
            stacklevel=3,
        )
        return False


@contextlib.contextmanager
def disabled():
    """Run a block on the PyTorch path (tests and A/B benchmarks of the kernels)."""
    saved = _state.get("off", False)
    _state["off"] = True
    try:
        yield
    finally:
        _state["off"] = saved


def available() -> bool:
    """Whether the fused kernels are loaded (building them on the first call)."""
    if _state.get("off"):
        return False
    if "ok" not in _state:
        with _build_lock:  # (two threads planning at once build and register the ops once)
            if "ok" not in _state:
                _state["ok"] = _build()
    return _state["ok"]


def usable(*tensors: Tensor) -> bool:
    """Kernels apply: loaded, no autograd graph to record, every tensor on CPU."""
    return not torch.is_grad_enabled() and all(t.device.type == "cpu" for t in tensors) and available()


def _ops():
    if not available():
        raise RuntimeError(
            "lerobot_modem: the fused planner kernels are not available here; check "
            "kernels.usable(...) before calling them"
        )
    return _state["ops"]


def critic_hidden(
    a: Tensor, zw: Tensor, bias: Tensor, w_a: Tensor, ln_w: Tensor, ln_b: Tensor, eps: float, out: Tensor
) -> Tensor:
    """out[r] = tanh(LayerNorm(a[r] @ w_a + zw[r % N] + bias) * ln_w + ln_b); a (R, A), zw (N, H),
    w_a (A, H), bias/ln_w/ln_b (H,) float32; out (R, H) float32 or bfloat16. Returns out."""
    _ops().critic_hidden(a, zw, bias, w_a, ln_w, ln_b, eps, out)
    return out


def elu_dot(x: Tensor, bias: Tensor, w: Tensor, b: float) -> Tensor:
    """ELU(x + bias) @ w + b in float32: x (R, H) and bias (H,) float32 or bfloat16, w (H,)
    float32 -> (R,)."""
    return _ops().elu_dot(x, bias, w, b)


def bias_elu_(x: Tensor, bias: Tensor | None = None) -> Tensor:
    """x = ELU(x + bias) in place on a contiguous float32 or bfloat16 tensor (..., H); bias None,
    (H,) or, for x (E, N, H), one row per member (E, 1, H), float32 or bfloat16. Returns x."""
    _ops().bias_elu_(x, bias)
    return x


def tanh(x: Tensor, out: Tensor | None = None) -> Tensor:
    """tanh of a contiguous float32 or bfloat16 CPU tensor into `out` (a new tensor, or x itself
    for in place), computed in float32 (bf16: rounded once, at the store; bitwise PyTorch's
    bf16 tanh on 1.3M normal values, 3.6x faster). Returns out."""
    out = torch.empty_like(x) if out is None else out
    _ops().tanh_out(x, out)
    return out


def shift_crop(
    frames: Tensor, first: int, dy: Tensor, dx: Tensor, pad: int, stack: int, out: Tensor
) -> Tensor:
    """out[b, y, x, j*C + c] = frames[b, first + j, c, clamp(y + dy[b] - pad), clamp(x + dx[b] - pad)]:
    the random-shift crops (replicate padding) of the frame stacks first .. first+stack-1, in
    one pass. frames (B, L, C, H, W) uint8 (read as x / 255), float32 or bfloat16, any strides;
    dy, dx (B,) int64; out (B, H, W, stack * C) float32 or bfloat16, contiguous. Returns out."""
    _ops().shift_crop(frames, first, dy, dx, pad, stack, out)
    return out
