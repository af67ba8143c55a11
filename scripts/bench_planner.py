"""Planner latency: MoDem-V2's `select_action` vs LeRobot's built-in TD-MPC, in one run.

Prints the CPU features that decide the matmul dtypes' speed (avx2, avx512f, avx512_bf16,
amx_bf16, PyTorch's CPU capability) and whether bf16 is native here (`lerobot_modem.utils.cpu`,
what `planner_dtype="auto"` uses); ms per action at the paper's configuration (510 samples, H=5,
5 learned pairs + the BC pair, 2 RGB-D cameras x 2 frames at 224 px) and at the CPU real-time
preset, in float32 and, where bf16 is native (or with `--dtypes float32,bfloat16`), bfloat16;
the analytical FLOPs per action and the achieved fraction of this machine's measured matmul
throughput; times use the fused CPU kernels when they are built
(`planner_ms_paper_<dtype>_pytorch_ops`: plain PyTorch ops instead); LeRobot's TD-MPC at its
default planning config in float32 (its default); and the ratios. With bf16: the
bfloat16-vs-float32 error of trajectory values and its effect on the elite set, with and without
the float32 re-score of the elite boundary (`planner_rescore`; bf16 times are with it, the
default, and `planner_ms_paper_bf16_no_rescore` without), TD-MPC under bf16 autocast, and the
ratios dtype for dtype. Without native bf16 (e.g. an AVX2-only CPU, where a bf16 matmul runs at
~1 GFLOP/s against ~60-170 in float32) every bf16 configuration is skipped and its keys are left
out: emulated, the full run would take well over 15 minutes. Times are the best over `--repeats`
rounds in each of which every configuration, ours and TD-MPC, is timed in turn (the least
disturbed run on a shared machine, and no side of a ratio gets a quieter phase of it). Ends with
key=value lines, the last `bench_wall_s` and `cpu_bf16_native=0|1`.

    python scripts/bench_planner.py            # full run: ~40 s on an AVX2-only CPU (float32 only)
    python scripts/bench_planner.py --smoke    # tiny sizes: checks the script, not the numbers
    python scripts/bench_planner.py --smoke --dtypes float32,bfloat16   # bf16 path, any CPU
"""

from __future__ import annotations

import argparse
import contextlib
import os
import time

START = time.perf_counter()  # the wall time printed includes the imports
os.environ.setdefault("HF_HUB_OFFLINE", "1")

import torch  # noqa: E402
from lerobot.configs.types import FeatureType, PolicyFeature  # noqa: E402
from lerobot.policies.tdmpc.configuration_tdmpc import TDMPCConfig  # noqa: E402
from lerobot.policies.tdmpc.modeling_tdmpc import TDMPCPolicy  # noqa: E402

from lerobot_modem.policy import ModemV2Config, ModemV2Policy, kernels  # noqa: E402
from lerobot_modem.policy.flops import planner_flops  # noqa: E402
from lerobot_modem.policy.planner import PlanSettings, plan  # noqa: E402
from lerobot_modem.policy.planning_model import planning_copy  # noqa: E402
from lerobot_modem.policy.presets import CPU_REALTIME, visual_features  # noqa: E402
from lerobot_modem.utils.bench import interleaved_best_ms, matmul_gflops, print_keys  # noqa: E402
from lerobot_modem.utils.cpu import MATMUL_FLAGS, cpu_features  # noqa: E402


def trained_like(policy: ModemV2Policy) -> ModemV2Policy:
    """Give the zero-initialised reward and critic outputs random weights, so values differ
    between trajectories as in a trained model (an untrained one ranks ties)."""
    g = torch.Generator().manual_seed(0)
    with torch.no_grad():
        m = policy.model
        m.reward[-1].weight.copy_(torch.randn(m.reward[-1].weight.shape, generator=g) * 0.05)
        m.q3.weight.copy_(torch.randn(m.q3.weight.shape, generator=g) * 0.05)
    policy.initialize_learned_from_bc()
    return policy.eval()


def make_policy(image_size: int, cameras, depth: bool, action_dim: int, **overrides) -> ModemV2Policy:
    inputs, outputs = visual_features(cameras, image_size, depth, 23, action_dim)
    cfg = ModemV2Config(
        input_features=inputs,
        output_features=outputs,
        device="cpu",
        push_to_hub=False,
        eval_agency_alpha=1.0,  # always the model branch: the expensive one
        horizon_start=overrides.pop("horizon", 5),
        **overrides,
    )
    torch.manual_seed(0)
    return trained_like(ModemV2Policy(cfg))


def select_action_call(policy: ModemV2Policy, rescore: int | None = None, fused: bool = True):
    """One `select_action` on a fixed observation (with `planner_rescore` set to `rescore` for
    the call when given: the same bf16 copy timed with and without the re-score; without the
    fused CPU kernels when not `fused`: the same policy on plain PyTorch ops)."""
    cfg = policy.config
    obs = {k: torch.rand(1, *f.shape) for k, f in cfg.input_features.items()}
    policy.reset()

    def call():
        saved = cfg.planner_rescore
        cfg.planner_rescore = saved if rescore is None else rescore
        try:
            with contextlib.nullcontext() if fused else kernels.disabled():
                policy.select_action(obs)
        finally:
            cfg.planner_rescore = saved

    return call


def bf16_agreement(policy: ModemV2Policy, seeds: int, rescore: int) -> dict[str, float]:
    """bf16 vs fp32 on the same samples, with `rescore` boundary trajectories re-evaluated in
    float32 (the planner_rescore setting): max relative error of the trajectory values, mean
    elite-set overlap, the share of the fp32 elites' softmax weight that bf16 keeps, the
    fraction of seeds with an identical elite set, and the largest change of the action."""
    cfg, bf16 = policy.config, planning_copy(policy.model, torch.bfloat16)
    default, cfg.planner_rescore = cfg.planner_rescore, rescore
    settings = PlanSettings(alpha=1.0, horizon=cfg.horizon, deterministic=True)
    errors, overlaps, weight_kept, action_err, unchanged = [], [], [], [], 0
    for seed in range(seeds):
        g = torch.Generator().manual_seed(seed)
        obs = {k: torch.rand(1, *f.shape, generator=g) for k, f in cfg.input_features.items()}
        policy.reset()
        images, state = policy._stack_online(obs), policy._state(obs, None)
        a32, _, i32 = plan(
            policy.model, images, state, settings, generator=torch.Generator().manual_seed(seed)
        )
        a16, _, i16 = plan(
            bf16,
            images,
            state,
            settings,
            generator=torch.Generator().manual_seed(seed),
            reference=policy.model,
        )
        action_err.append((a32 - a16).abs().max().item())
        v32, v16 = i32.values["model"][0], i16.values["model"][0]
        errors.append(((v16 - v32).abs().max() / v32.abs().max().clamp_min(1e-8)).item())
        top32 = v32.topk(cfg.num_elites)
        e32, e16 = top32.indices.tolist(), set(v16.topk(cfg.num_elites).indices.tolist())
        w32 = torch.softmax(cfg.temperature * (top32.values - top32.values[0]), 0)
        overlaps.append(len(set(e32) & e16) / cfg.num_elites)
        weight_kept.append(sum(w.item() for w, i in zip(w32, e32, strict=True) if i in e16))
        unchanged += set(e32) == e16
    n = len(errors)
    cfg.planner_rescore = default
    return {
        "bf16_value_max_rel_err": max(errors),
        "bf16_elite_overlap": sum(overlaps) / n,
        "bf16_elite_weight_kept": sum(weight_kept) / n,
        "bf16_elite_set_unchanged_frac": unchanged / n,
        "bf16_action_max_abs_err": max(action_err),
    }


def tdmpc_call(image_size: int, smoke: bool, bf16: bool):
    """LeRobot 0.6.1's TD-MPC (FOWM) select_action at its default planning config, a fresh plan
    each call (no queued actions); `bf16`: under CPU autocast (LeRobot's TD-MPC has no dtype
    option: its planner makes float32 tensors, which autocast runs in bf16 where it can)."""
    cfg = TDMPCConfig(
        input_features={
            "observation.image": PolicyFeature(FeatureType.VISUAL, (3, image_size, image_size)),
            "observation.state": PolicyFeature(FeatureType.STATE, (23,)),
        },
        output_features={"action": PolicyFeature(FeatureType.ACTION, (6,))},
        device="cpu",
        push_to_hub=False,
    )
    if smoke:
        cfg.n_gaussian_samples, cfg.n_pi_samples, cfg.cem_iterations, cfg.n_elites = 16, 4, 1, 4
    torch.manual_seed(0)
    policy = TDMPCPolicy(cfg).eval()
    obs = {
        "observation.image": torch.rand(1, 3, image_size, image_size),
        "observation.state": torch.rand(1, 23),
    }

    def call():
        policy.reset()
        with torch.autocast("cpu", dtype=torch.bfloat16, enabled=bf16):
            policy.select_action(dict(obs))

    return call


DTYPES = {"float32": "fp32", "bfloat16": "bf16"}


def planner_dtypes(arg: str | None, native: bool, parser: argparse.ArgumentParser) -> list[str]:
    """The planner dtypes to time: `--dtypes` (comma-separated; float32, the baseline of every
    ratio, always), by default float32 plus bfloat16 where this CPU computes it natively."""
    if arg is None:
        return ["float32", "bfloat16"] if native else ["float32"]
    dtypes = [d.strip() for d in arg.split(",") if d.strip()]
    unknown = sorted(set(dtypes) - set(DTYPES))
    if unknown:
        parser.error(f"--dtypes: unknown {unknown}; expected a comma-separated subset of {list(DTYPES)}")
    if "float32" not in dtypes:
        parser.error("--dtypes: float32 is required (the baseline of every ratio)")
    return [d for d in DTYPES if d in dtypes]


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--repeats", type=int, default=8, help="timing rounds (every config each round)")
    parser.add_argument("--seeds", type=int, default=20, help="seeded cases for the bf16 agreement")
    parser.add_argument(
        "--dtypes",
        default=None,
        help="comma-separated planner dtypes to time, float32 always (default: float32, plus "
        "bfloat16 where this CPU computes it natively; --dtypes float32,bfloat16 forces bf16)",
    )
    parser.add_argument("--smoke", action="store_true", help="tiny sizes, to test the script itself")
    args = parser.parse_args()
    torch.set_num_threads(int(os.environ.get("BENCH_THREADS", torch.get_num_threads())))
    reps = 2 if args.smoke else args.repeats

    features = cpu_features()
    native = bool(features["bf16_native"])
    dtypes = planner_dtypes(args.dtypes, native, parser)
    bf16 = "bfloat16" in dtypes
    flags = " ".join(f"{f}={'?' if features[f] is None else int(bool(features[f]))}" for f in MATMUL_FLAGS)
    print(
        f"CPU features: {flags}, torch CPU capability {features['torch_cpu_capability']}; "
        f"bf16 {'native' if native else 'NOT native'}: {features['bf16_reason']}"
    )
    if not bf16:
        print(
            "bf16 skipped: not native on this CPU (would take minutes); --dtypes float32,bfloat16 forces it"
        )
    elif not native:
        print("bf16 forced on a CPU without native bf16: emulated, expect minutes")

    # smoke: small matmuls (a forced bf16 check stays quick without native bf16)
    shapes = ((256, 256, 256),) if args.smoke else ((4096, 1024, 1024), (2048, 512, 512))
    peak = {
        dt: matmul_gflops(getattr(torch, dt), repeats=3 if args.smoke else 10, shapes=shapes) for dt in dtypes
    }
    if args.smoke:
        sizes = {
            "paper": lambda: make_policy(
                32, ("left",), False, 6, num_samples=20, num_elites=4, mlp_dim=32, horizon=5
            ),
            "cpu_preset": lambda: make_policy(
                32, ("right",), False, 5, num_samples=12, num_elites=4, mlp_dim=32, ensemble_size=4
            ),
        }
    else:
        sizes = {
            "paper": lambda: make_policy(224, ("left", "right"), True, 6),
            "cpu_preset": lambda: make_policy(64, ("right",), False, 5, **CPU_REALTIME),
        }
    # One policy per (config, dtype), identical weights: switching the dtype of one policy
    # would rebuild its bf16 copy at every call.
    policies = {}
    for name, make in sizes.items():
        for dtype in dtypes:
            policies[name, DTYPES[dtype]] = make()
            policies[name, DTYPES[dtype]].config.planner_dtype = dtype
    td_size = 64 if args.smoke else 84
    calls = {f"{name}_{short}": (select_action_call(policy), 2) for (name, short), policy in policies.items()}
    for dtype in dtypes:
        short = DTYPES[dtype]
        calls[f"paper_{short}_pytorch_ops"] = (select_action_call(policies["paper", short], fused=False), 2)
    calls["tdmpc_fp32"] = (tdmpc_call(td_size, args.smoke, bf16=False), 1)
    if bf16:
        paper = policies["paper", "bf16"]
        rescore = paper.config.planner_rescore
        calls["paper_bf16_no_rescore"] = (select_action_call(paper, rescore=0), 2)
        calls["tdmpc_bf16"] = (tdmpc_call(td_size, args.smoke, bf16=True), 1)
    times = interleaved_best_ms(calls, rounds=reps)

    results: dict[str, float] = {}
    rows = []
    for (name, short), policy in policies.items():
        flops = planner_flops(policy.config)
        ms = times[f"{name}_{short}"]
        achieved = flops / (ms * 1e-3) / 1e9
        dtype = policy.config.planner_dtype
        results[f"planner_ms_{name}_{short}"] = ms
        results[f"matmul_efficiency_{name}_{short}"] = achieved / peak[dtype]
        rows.append((name, short, ms, flops / 1e9, achieved, achieved / peak[dtype]))
    tdmpc = times["tdmpc_fp32"]
    best_paper = min(results[f"planner_ms_paper_{DTYPES[d]}"] for d in dtypes)
    best_dtype = min(dtypes, key=lambda d: results[f"planner_ms_paper_{DTYPES[d]}"])

    print("\nmeasured matmul throughput: " + ", ".join(f"{DTYPES[d]} {peak[d]:.0f} GFLOP/s" for d in dtypes))
    print(f"{'config':<11} {'dtype':<5} {'ms/action':>10} {'GFLOP':>7} {'GFLOP/s':>8} {'of peak':>8}")
    for name, short, ms, gflop, achieved, eff in rows:
        print(f"{name:<11} {short:<5} {ms:>10.1f} {gflop:>7.2f} {achieved:>8.0f} {eff:>8.0%}")
    print(
        f"LeRobot TD-MPC select_action (default planning config, one {td_size} px camera): "
        f"{tdmpc:.1f} ms float32 (its default)"
        + (f", {times['tdmpc_bf16']:.1f} ms under bf16 autocast" if bf16 else "")
    )
    print(
        f"fused CPU kernels (lerobot_modem.policy.kernels): {'used' if kernels.available() else 'NOT available'}; "
        "paper config on plain PyTorch ops instead: "
        + ", ".join(f"{DTYPES[d]} {times[f'paper_{DTYPES[d]}_pytorch_ops']:.1f} ms/action" for d in dtypes)
    )
    same_dtype = f"fp32 {tdmpc / results['planner_ms_paper_fp32']:.1f}x"
    if bf16:
        same_dtype += f", bf16 {times['tdmpc_bf16'] / results['planner_ms_paper_bf16']:.1f}x"
    print(
        f"speedup vs TD-MPC at its default (float32): paper config {tdmpc / best_paper:.1f}x (our best "
        f"dtype, {DTYPES[best_dtype]}), CPU preset fp32 {tdmpc / results['planner_ms_cpu_preset_fp32']:.1f}x; "
        f"same dtype on both sides: {same_dtype} (all timed interleaved, best of {reps} rounds)"
    )
    bf16_keys: dict[str, float] = {}
    if bf16:
        seeds = 3 if args.smoke else args.seeds
        agreement = bf16_agreement(paper, seeds, rescore)
        plain = bf16_agreement(paper, seeds, 0)
        no_rescore_ms = times["paper_bf16_no_rescore"]
        print(
            f"bf16 vs fp32 (same samples, {seeds} seeds): value error {agreement['bf16_value_max_rel_err']:.2e} "
            f"(max, relative); with the float32 re-score of the {rescore} trajectories at the elite boundary "
            f"(planner_rescore, the default): identical elite set in "
            f"{agreement['bf16_elite_set_unchanged_frac']:.0%} of cases, elites shared "
            f"{agreement['bf16_elite_overlap']:.1%}, action change <= "
            f"{agreement['bf16_action_max_abs_err']:.1e}; without it ({no_rescore_ms:.1f} ms/action): identical "
            f"in {plain['bf16_elite_set_unchanged_frac']:.0%}, shared {plain['bf16_elite_overlap']:.1%} "
            f"(swaps at the {paper.config.num_elites}th-rank boundary)"
        )
        bf16_keys = {
            "planner_ms_paper_bf16": results["planner_ms_paper_bf16"],
            "planner_ms_cpu_preset_bf16": results["planner_ms_cpu_preset_bf16"],
            "lerobot_tdmpc_ms_bf16_autocast": times["tdmpc_bf16"],
            "speedup_vs_lerobot_tdmpc_bf16": times["tdmpc_bf16"] / results["planner_ms_paper_bf16"],
            "matmul_gflops_bf16": peak["bfloat16"],
            "matmul_efficiency_bf16": results["matmul_efficiency_paper_bf16"],
            **agreement,
            "planner_ms_paper_bf16_no_rescore": no_rescore_ms,
            "bf16_elite_set_unchanged_frac_no_rescore": plain["bf16_elite_set_unchanged_frac"],
            "planner_ms_paper_bf16_pytorch_ops": times["paper_bf16_pytorch_ops"],
        }
    print(
        f"control period 80 ms: paper {DTYPES[best_dtype]} {'meets' if best_paper < 80 else 'MISSES'} it; "
        f"CPU preset fp32 {'meets' if results['planner_ms_cpu_preset_fp32'] < 40 else 'MISSES'} the 40 ms target"
    )
    print(f"wall time {time.perf_counter() - START:.0f} s (dtypes: {', '.join(dtypes)})\n")
    print_keys(
        {
            "planner_ms_paper_fp32": results["planner_ms_paper_fp32"],
            "planner_ms_cpu_preset_fp32": results["planner_ms_cpu_preset_fp32"],
            "lerobot_tdmpc_ms": tdmpc,
            "speedup_vs_lerobot_tdmpc": tdmpc / best_paper,
            "speedup_vs_lerobot_tdmpc_fp32": tdmpc / results["planner_ms_paper_fp32"],
            "speedup_cpu_preset_vs_lerobot_tdmpc": tdmpc / results["planner_ms_cpu_preset_fp32"],
            "planner_gflop_paper": planner_flops(policies["paper", "fp32"].config) / 1e9,
            "matmul_gflops_fp32": peak["float32"],
            "matmul_efficiency_fp32": results["matmul_efficiency_paper_fp32"],
            "fused_kernels": int(kernels.available()),
            "planner_ms_paper_fp32_pytorch_ops": times["paper_fp32_pytorch_ops"],
            **bf16_keys,
            "bench_wall_s": time.perf_counter() - START,
            "cpu_bf16_native": int(native),
        }
    )


if __name__ == "__main__":
    main()
