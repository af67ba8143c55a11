"""The fused CPU planner kernels against the PyTorch ops they replace (lerobot_modem.policy.kernels)."""

import contextlib
import os
import shutil
import subprocess
import sys
import threading
import time
import warnings

import pytest
import torch
import torch.nn.functional as F  # noqa: N812

from lerobot_modem.policy import ModemV2Policy, kernels
from lerobot_modem.policy.planner import PlanSettings, plan
from lerobot_modem.policy.planning_model import planning_copy
from tests.policy.conftest import observation, tiny_config

# Where no compiler is installed the kernels cannot exist (the planner falls back, see the last
# test); where one is, they must build: CI would otherwise test only the fallback.
HAS_COMPILER = bool(shutil.which("g++") or shutil.which("c++")) and bool(shutil.which("ninja"))
SWITCHED_OFF = os.environ.get("LEROBOT_MODEM_KERNELS") == "0"
needs_kernels = pytest.mark.skipif(not kernels.available(), reason="fused kernels not built here")

H, N, A = 64, 37, 5


def _critic_inputs(rows_per_n: int = 3, seed: int = 0):
    g = torch.Generator().manual_seed(seed)
    a = torch.rand(rows_per_n * N, A, generator=g) * 2 - 1
    zw, bias = torch.randn(N, H, generator=g), torch.randn(H, generator=g) * 0.1
    w_a = torch.randn(A, H, generator=g) * 0.5
    ln_w, ln_b = torch.rand(H, generator=g) + 0.5, torch.randn(H, generator=g) * 0.1
    return a, zw, bias, w_a, ln_w, ln_b


def _critic_reference(a, zw, bias, w_a, ln_w, ln_b):
    x = (a @ w_a).view(-1, N, H) + zw + bias
    return torch.tanh(F.layer_norm(x, (H,), ln_w, ln_b)).view(-1, H)


@needs_kernels
def test_critic_hidden_is_first_layer_layernorm_tanh_in_both_output_dtypes():
    args = _critic_inputs()
    expected = _critic_reference(*args)
    with torch.no_grad():
        out32 = kernels.critic_hidden(*args, 1e-5, torch.empty(len(args[0]), H))
        out16 = kernels.critic_hidden(*args, 1e-5, torch.empty(len(args[0]), H, dtype=torch.bfloat16))
    assert (out32 - expected).abs().max() < 1e-6
    # bf16: tanh to 1e-4 (a Pade approximant on AVX-512), rounded once: within half a bf16 step
    # (2^-9 below 1) + 1e-4 of the exact value, and almost always PyTorch's bf16 value
    assert out16.dtype == torch.bfloat16
    assert (out16.float() - expected).abs().max() <= 2**-9 + 1e-4
    assert (out16 == expected.bfloat16()).float().mean() > 0.99


@needs_kernels
def test_critic_hidden_bf16_tanh_over_the_whole_range():
    g = torch.Generator().manual_seed(4)
    x = torch.randn(400, H, generator=g, dtype=torch.float64)
    x = ((x - x.mean(1, keepdim=True)) / x.std(1, unbiased=False, keepdim=True)).float()  # LN ~ identity
    a, w_a = torch.zeros(len(x), 1), torch.zeros(1, H)
    for gain in (0.3, 1.0, 4.0):  # tanh inputs up to ~ +-16
        ln_w = torch.full((H,), gain)
        out = kernels.critic_hidden(
            a, x, torch.zeros(H), w_a, ln_w, torch.zeros(H), 1e-5, torch.empty(x.shape, dtype=torch.bfloat16)
        )
        exact = torch.tanh(F.layer_norm(x.double(), (H,), ln_w.double(), eps=1e-5))
        assert (out.double() - exact).abs().max() <= 2**-9 + 1e-4
        assert (out == exact.float().bfloat16()).float().mean() > 0.999


@needs_kernels
def test_elu_dot_is_bias_elu_and_the_scalar_output_layer():
    g = torch.Generator().manual_seed(1)
    x, bias, w = torch.randn(50, H, generator=g), torch.randn(H, generator=g), torch.randn(H, generator=g)
    with torch.no_grad():
        for dtype in (torch.float32, torch.bfloat16):
            xd = x.to(dtype)
            expected = F.elu(xd.float() + bias) @ w + 0.25
            got = kernels.elu_dot(xd, bias, w, 0.25)
            assert got.dtype == torch.float32 and got.shape == (50,)
            assert torch.allclose(got, expected, atol=1e-5, rtol=1e-5)


@needs_kernels
def test_bias_elu_applies_each_members_bias_in_place():
    g = torch.Generator().manual_seed(2)
    x, bias = torch.randn(3, 11, H, generator=g), torch.randn(3, 1, H, generator=g)
    with torch.no_grad():
        for dtype in (torch.float32, torch.bfloat16):
            xd = x.to(dtype)
            expected = F.elu(xd.float() + bias).to(dtype)
            got = kernels.bias_elu_(xd, bias.to(dtype))
            assert got is xd  # in place
            tol = 2.4e-7 if dtype == torch.float32 else 2**-7  # bf16: one rounding of the sum
            assert (got.float() - expected.float()).abs().max() <= tol * expected.abs().max().clamp_min(1)
        shared = torch.randn(H, generator=g)
        assert torch.allclose(kernels.bias_elu_(x.clone(), shared), F.elu(x + shared), atol=3e-7)


@needs_kernels
def test_non_finite_values_stay_visible():
    """The planner replaces non-finite plans by the BC action: the kernels must not hide them."""
    nan, inf = float("nan"), float("inf")
    x = torch.tensor([[nan, inf, -inf, 0.0] * (H // 4)])
    with torch.no_grad():
        elu = kernels.bias_elu_(x.clone())
        assert elu[0, 0].isnan() and elu[0, 1] == inf and elu[0, 2] == -1.0 and elu[0, 3] == 0.0
        assert kernels.elu_dot(x, torch.zeros(H), torch.ones(H), 0.0).isnan().all()
        a, zw, bias, w_a, ln_w, ln_b = _critic_inputs()
        a[4, 0] = nan
        out = kernels.critic_hidden(
            a, zw, bias, w_a, ln_w, ln_b, 1e-5, torch.empty(len(a), H, dtype=torch.bfloat16)
        )
        assert out[4].isnan().all() and torch.isfinite(out[torch.arange(len(a)) != 4]).all()


@needs_kernels
def test_bad_inputs_name_the_argument():
    a, zw, bias, w_a, ln_w, ln_b = _critic_inputs()
    out = torch.empty(len(a), H)
    with pytest.raises(RuntimeError, match="w_a must be float32"):
        kernels.critic_hidden(a, zw, bias, w_a.double(), ln_w, ln_b, 1e-5, out)
    with pytest.raises(RuntimeError, match="multiple of rows of zw"):
        kernels.critic_hidden(a[:-1], zw, bias, w_a, ln_w, ln_b, 1e-5, out[:-1])
    with pytest.raises(RuntimeError, match="out must be"):
        kernels.critic_hidden(a, zw, bias, w_a, ln_w, ln_b, 1e-5, torch.empty(len(a), H, dtype=torch.float16))
    with pytest.raises(RuntimeError, match="x must be contiguous"):
        kernels.bias_elu_(torch.randn(H, 4).t())
    with pytest.raises(RuntimeError, match=r"x must be \(R, H\)"):
        kernels.elu_dot(torch.randn(3, H), torch.zeros(H), torch.ones(H + 1), 0.0)


@needs_kernels
def test_tanh_in_both_dtypes_in_place_or_not():
    g = torch.Generator().manual_seed(3)
    x = torch.randn(1000, 77, generator=g) * 4  # odd row length: the masked tail
    out = kernels.tanh(x)
    assert out.data_ptr() != x.data_ptr() and (out - torch.tanh(x)).abs().max() <= 3e-7
    half = x.bfloat16()
    assert torch.equal(kernels.tanh(half), torch.tanh(half))  # rounded once: PyTorch's values
    same = half.clone()
    assert kernels.tanh(same, out=same).data_ptr() == same.data_ptr() and torch.equal(same, torch.tanh(half))
    with pytest.raises(RuntimeError, match="out must be x's dtype and size"):
        kernels.tanh(x, out=torch.empty(1000, 77, dtype=torch.bfloat16))


@needs_kernels
def test_shift_crop_bad_inputs_name_the_argument():
    frames = torch.zeros(2, 3, 3, 8, 8, dtype=torch.uint8)
    dy = dx = torch.zeros(2, dtype=torch.long)
    out = torch.empty(2, 8, 8, 6)
    with pytest.raises(RuntimeError, match="frames must be uint8, float32 or bfloat16"):
        kernels.shift_crop(frames.double(), 0, dy, dx, 1, 2, out)
    with pytest.raises(RuntimeError, match="must lie in the window"):
        kernels.shift_crop(frames, 2, dy, dx, 1, 2, out)
    with pytest.raises(RuntimeError, match=r"dy, dx must be \(B,\) int64"):
        kernels.shift_crop(frames, 0, dy.int(), dx, 1, 2, out)
    with pytest.raises(RuntimeError, match=r"out must be \(B, H, W, stack \* C\)"):
        kernels.shift_crop(frames, 0, dy, dx, 1, 2, torch.empty(2, 8, 8, 3))
    with pytest.raises(RuntimeError, match="out must be float32 or bfloat16"):
        kernels.shift_crop(frames, 0, dy, dx, 1, 2, torch.empty(2, 8, 8, 6, dtype=torch.float16))


@needs_kernels
@pytest.mark.parametrize("method", ["modem_v2", "modem_v1"])
def test_planning_with_the_kernels_equals_planning_without(method):
    """float32: the same values, elites and action up to float32 rounding; bf16: the same plan up
    to bf16 rounding, and the same elite set once the boundary is re-scored in float32."""
    torch.manual_seed(0)
    cfg = tiny_config(method, num_samples=600, num_elites=40, mlp_dim=64)  # > 256 rows per head
    policy = ModemV2Policy(cfg).eval()
    with torch.no_grad():
        policy.model.q3.weight.normal_(std=0.1)
        policy.model.reward[-1].weight.normal_(std=0.1)
    policy.initialize_learned_from_bc()
    obs = observation(cfg)
    images, state = policy._stack_online(obs), policy._state(obs, None)
    settings = PlanSettings(alpha=1.0, horizon=cfg.horizon, deterministic=True)
    low = planning_copy(policy.model, torch.bfloat16)

    def run(model, fused):
        with torch.no_grad(), contextlib.ExitStack() as stack:
            if not fused:
                stack.enter_context(kernels.disabled())
            g = torch.Generator().manual_seed(3)
            return plan(model, images, state, settings, generator=g, reference=policy.model)

    (a_f, _, i_f), (a_p, _, i_p) = run(policy.model, True), run(policy.model, False)
    v_f, v_p = i_f.values["model"], i_p.values["model"]
    assert torch.allclose(v_f, v_p, rtol=1e-5, atol=1e-5)
    assert torch.allclose(a_f, a_p, atol=1e-5)
    if method == "modem_v2":
        (b_f, _, j_f), (b_p, _, j_p) = run(low, True), run(low, False)
        assert j_f.rescored > 0 and j_p.rescored > 0
        scale = v_p.abs().max()
        assert (j_f.values["model"] - j_p.values["model"]).abs().max() < 2e-2 * scale
        elites = [set(i.values["model"][0].topk(cfg.num_elites).indices.tolist()) for i in (j_f, i_p)]
        assert elites[0] == elites[1]  # the fused bf16 plan keeps float32's elite set
        assert (b_f - b_p).abs().max() < 2e-2


@pytest.mark.skipif(not HAS_COMPILER or SWITCHED_OFF, reason="no C++ compiler / ninja, or switched off")
def test_the_kernels_build_where_a_compiler_is_present():
    assert kernels.available(), "g++ and ninja are installed but the fused kernels did not build"


PORTABLE_CHECK = """
import torch, torch.nn.functional as F
from lerobot_modem.policy import kernels
assert kernels.available()
g = torch.Generator().manual_seed(0)
x, bias, w = torch.randn(37, 70, generator=g), torch.randn(70, generator=g), torch.randn(70, generator=g)
with torch.no_grad():
    assert torch.allclose(kernels.bias_elu_(x.clone(), bias), F.elu(x + bias), atol=3e-7)
    assert torch.allclose(kernels.elu_dot(x, bias, w, 0.5), F.elu(x + bias) @ w + 0.5, atol=1e-5)
    a, zw, wa = torch.rand(74, 3, generator=g), torch.randn(37, 70, generator=g), torch.randn(3, 70, generator=g)
    out = kernels.critic_hidden(a, zw, bias, wa, w.abs(), bias, 1e-5, torch.empty(74, 70))
    ref = torch.tanh(F.layer_norm((a @ wa).view(2, 37, 70) + zw + bias, (70,), w.abs(), bias)).view(74, 70)
    assert (out - ref).abs().max() < 1e-6
frames = torch.randint(0, 256, (2, 3, 5, 7, 3), dtype=torch.uint8).permute(0, 1, 4, 2, 3)
dy, dx = torch.tensor([0, 4]), torch.tensor([3, 1])
crop = kernels.shift_crop(frames, 1, dy, dx, 2, 2, torch.empty(2, 5, 7, 6, dtype=torch.bfloat16))
padded = F.pad(frames[:, 1:3].flatten(1, 2).float() / 255, (2, 2, 2, 2), mode="replicate")
for i in range(2):
    assert torch.equal(crop[i].permute(2, 0, 1), padded[i, :, dy[i] : dy[i] + 5, dx[i] : dx[i] + 7].bfloat16())
x = torch.randn(3, 37, generator=g) * 4
assert (kernels.tanh(x) - torch.tanh(x)).abs().max() <= 3e-7
assert (kernels.tanh(x.bfloat16()).float() - torch.tanh(x.bfloat16()).float()).abs().max() <= 2**-8
print("portable ok")
"""


@pytest.mark.slow
@pytest.mark.skipif(not HAS_COMPILER or SWITCHED_OFF, reason="no C++ compiler / ninja, or switched off")
def test_the_portable_loops_build_and_match_pytorch():
    """Built without AVX-512 (the loops every other x86 CPU runs), odd sizes (masked tails)."""
    env = dict(os.environ, LEROBOT_MODEM_KERNELS_CFLAGS="-mno-avx512f")
    out = subprocess.run(
        [sys.executable, "-c", PORTABLE_CHECK], env=env, capture_output=True, text=True, timeout=300
    )
    assert out.returncode == 0 and "portable ok" in out.stdout, out.stderr[-2000:]


def test_the_kernels_can_be_switched_off_and_a_failed_build_falls_back(tmp_path, monkeypatch):
    env = dict(os.environ, LEROBOT_MODEM_KERNELS="0")
    code = "from lerobot_modem.policy import kernels; print(kernels.available())"
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"

    monkeypatch.delenv("LEROBOT_MODEM_KERNELS", raising=False)
    broken = tmp_path / "broken.cpp"
    broken.write_text("this is not C++\n")
    monkeypatch.setattr(kernels, "_SOURCE", broken)
    monkeypatch.setattr(kernels, "_name", lambda: "modem_planner_ops_broken_test")
    with pytest.warns(UserWarning, match="could not be built"):
        assert kernels._build() is False
    with kernels.disabled():
        assert not kernels.available() and not kernels.usable(torch.zeros(1))
    with pytest.raises(RuntimeError, match="not available"), kernels.disabled():
        kernels.bias_elu_(torch.zeros(4))


def test_the_kernels_are_built_when_the_policy_is_made_not_at_its_first_action(monkeypatch):
    """A robot run connects after the policy exists: the ~15 s build must be over by then."""
    calls = []
    monkeypatch.setattr(kernels, "_state", {})
    monkeypatch.setattr(kernels, "_build", lambda: calls.append("build") or False)
    ModemV2Policy(tiny_config())
    assert calls == ["build"]
    ModemV2Policy(tiny_config())  # built (or found missing) once per process
    assert calls == ["build"]


def test_a_build_lock_left_by_a_dead_process_is_removed_and_a_live_one_is_waited_for(tmp_path):
    lock = tmp_path / "lock"
    lock.touch()
    old = time.time() - 2 * kernels.STALE_BUILD_LOCK_S
    os.utime(lock, (old, old))
    with pytest.warns(UserWarning, match="has died"):
        kernels.clear_stale_build_lock(tmp_path)
    assert not lock.exists()

    lock.touch()  # a build in progress: released after 0.3 s, never removed by the waiter
    threading.Timer(0.3, lock.unlink).start()
    start = time.monotonic()
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        kernels.clear_stale_build_lock(tmp_path, poll_s=0.05)
    assert time.monotonic() - start >= 0.25
