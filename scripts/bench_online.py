"""Online-engine throughput: env steps per second of the whole training loop, in one run.

One online env step costs its share of everything the engine does per episode: planning the
action, the env step (physics + rendering), writing the episode to the online dataset, caching
the frozen BC encoder's features of the episode's frames (`bc_cache`), and one model update
(UTD 1); `other` is what the loop spends outside those parts. Measured on the simulated planar
push with the quickstart's settings
(64 px, one camera, 2 stacked frames, CPU preset K=4 N=255, batch 64, UTD 1) and in the state
mode (privileged object state, no camera). Each measurement runs in its own process: a short
real run (1 seeding episode, a few initial-fit updates, then `--episodes` online episodes), timed
from the end of the first online episode to the end of the last (so BC, the initial fit and the
kernels' first build are not counted), with the time split by part.

`--baseline <commit>` runs the same measurement on that commit's engine (a git worktree of it,
with this checkout's venv) in the same run, so the speedup compares two codes on one machine.
`--repeats N` measures each engine N times, ours and the baseline alternately (a VM's drift then
hits both alike), and pools them: steps over the summed time, each part weighted by steps.

    python scripts/bench_online.py                            # pixels (64 px) and state
    python scripts/bench_online.py --baseline 05cdd1a         # ... and the old engine beside it
    python scripts/bench_online.py --smoke                    # tiny sizes: checks the script only
    python scripts/bench_online.py --update-dtype bfloat16 --baseline 05cdd1a   # bf16 updates (native bf16 only)
    python scripts/bench_online.py --obs pixels --baseline 05cdd1a --repeats 3  # alternate, pool

Ends with key=value lines: online_steps_per_s_64, online_steps_per_s_state (and with a
baseline: baseline_online_steps_per_s_64, speedup_online_64), plus the split in ms per step, and
the update against the machine's FLOP floor: online_update_gflop_<obs> (FLOPs of one update,
counted by PyTorch's FlopCounterMode on the run's last batch), online_update_gflops_<obs> (those
over the measured update time), matmul_gflops_fp32_<obs> (this machine's float32 matmul peak,
measured in the same process) and online_update_flop_efficiency_<obs> (their ratio: 1 = the
update runs at the matmul peak, so only fewer FLOPs or another precision can make it faster);
update_bf16 (1 when this checkout's runs updated in bfloat16: `--update-dtype bfloat16`, or
`auto` / the default resolving to it on a native-bf16 CPU).
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import sys
import tempfile
import time
from collections import defaultdict
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")
os.environ.setdefault("HF_HUB_OFFLINE", "1")

REPO = Path(__file__).resolve().parents[1]
EPISODE_LENGTH = 50
PARTS = ("plan", "env", "update", "dataset", "bc_cache")
# the split as printed: the timed parts and what the loop spends outside them
COLUMNS = (*PARTS, "other")


def worker(obs: str, episodes: int, smoke: bool, out_dir: Path, update_dtype: str = "default") -> dict:
    """One timed run of the engine importable from sys.path (this checkout or a baseline's)."""

    import lerobot_modem  # noqa: F401
    from lerobot_modem.envs import ModemPlanarPushEnvConfig
    from lerobot_modem.envs.base import ModemFrankaEnv
    from lerobot_modem.online import engine
    from lerobot_modem.online.config import DemoConfig, EvalConfig, OnlineConfig
    from lerobot_modem.online.dataset_sync import EpisodeDatasetWriter
    from lerobot_modem.policy import ModemV2Config
    from lerobot_modem.policy.presets import CPU_REALTIME

    spent: dict[str, float] = defaultdict(float)

    def timed(owner, name: str, part: str) -> None:
        original = getattr(owner, name)

        def wrapper(*args, **kwargs):
            start = time.perf_counter()
            try:
                return original(*args, **kwargs)
            finally:
                spent[part] += time.perf_counter() - start

        setattr(owner, name, wrapper)

    timed(engine, "act", "plan")
    timed(ModemFrankaEnv, "step", "env")
    timed(EpisodeDatasetWriter, "write_episode", "dataset")
    for name in ("fill_bc_features", "fill_bc_latents"):  # this engine's BC encoder cache, or an older one's
        if hasattr(engine, name):
            timed(engine, name, "bc_cache")
    last_update: list[tuple] = []  # (learner, args, kwargs) of the latest update, for its FLOP count
    try:  # the learner exists from this engine on; an older engine updates in a closure
        from lerobot_modem.online.learner import Learner

        timed(Learner, "update", "update")
        counted = Learner.update

        def keep_last(self, *args, **kwargs):
            last_update[:] = [(self, args, kwargs)]
            return counted(self, *args, **kwargs)

        Learner.update = keep_last
    except ImportError:
        pass
    marks: list[tuple[float, dict[str, float]]] = []
    append_csv = engine.append_csv

    def mark(path, row):
        append_csv(path, row)
        if row["phase"] == "online":
            marks.append((time.perf_counter(), dict(spent)))

    engine.append_csv = mark
    sizes = (
        dict(mlp_dim=32, latent_dim=16, num_samples=20, num_elites=4, ensemble_size=3)
        if smoke
        else CPU_REALTIME
    )
    seed_steps = EPISODE_LENGTH
    cfg = OnlineConfig(
        env=ModemPlanarPushEnvConfig(image_size=32 if smoke else 64, obs_type=obs),
        policy=ModemV2Config(
            device="cpu",
            push_to_hub=False,
            seed_steps=seed_steps,
            agency_ramp_steps=episodes * EPISODE_LENGTH,
            horizon_ramp_steps=1,  # plan at the full horizon H = 5 from the first online step
            **sizes,
            # only named when given, so an older engine's config (no such field) runs
            **({} if update_dtype == "default" else {"update_dtype": update_dtype}),
        ),
        demos=DemoConfig(num_episodes=2),
        eval=EvalConfig(freq=10**9, episodes=1),
        output_dir=out_dir,
        total_steps=seed_steps + (episodes + 1) * EPISODE_LENGTH,
        bc_steps=5,
        initial_fit_updates=5,
        batch_size=8 if smoke else 64,
        save_freq=10**9,
    )
    engine.train(cfg)
    (t0, s0), (t1, s1) = marks[0], marks[-1]
    steps = (len(marks) - 1) * EPISODE_LENGTH
    split = {part: (s1.get(part, 0.0) - s0.get(part, 0.0)) / steps * 1e3 for part in PARTS}
    if "update" not in s1:  # older engine: the update is what the other parts leave
        split["update"] = (t1 - t0) / steps * 1e3 - sum(v for k, v in split.items() if k != "update")
    split["other"] = (t1 - t0) / steps * 1e3 - sum(split[part] for part in PARTS)
    code = str(Path(lerobot_modem.__file__).resolve().parents[1])
    result = {"steps_per_s": steps / (t1 - t0), "ms_per_step": split, "steps": steps, "code": code}
    result["update_bf16"] = update_ran_in_bf16(cfg.policy)
    if last_update:
        result.update(update_flops(*last_update[0]))
    return result


def update_ran_in_bf16(policy_config) -> int:
    """1 when this engine's updates ran in bfloat16 (`update_dtype`, 'auto' resolved here),
    0 otherwise (and for an engine older than the field)."""
    import torch

    try:
        from lerobot_modem.policy.modeling_modem_v2 import resolve_dtype
    except ImportError:  # an engine before 'auto': the field itself, if it has one
        return int(getattr(policy_config, "update_dtype", "float32") == "bfloat16")
    return int(resolve_dtype("update_dtype", policy_config.update_dtype, "cpu") == torch.bfloat16)


def update_flops(learner, args: tuple, kwargs: dict) -> dict:
    """The FLOPs of one more update on the run's last batch (PyTorch's FlopCounterMode: every
    matmul and convolution, forward and backward) and this machine's float32 matmul throughput
    measured in the same process and threads: what the update would take at the matmul peak."""
    import torch
    from torch.utils.flop_counter import FlopCounterMode

    from lerobot_modem.utils.bench import matmul_gflops

    with FlopCounterMode(display=False) as counter:
        learner.update(*args, **kwargs)
    return {"update_gflop": counter.get_total_flops() / 1e9, "matmul_gflops": matmul_gflops(torch.float32)}


def measure(obs: str, episodes: int, smoke: bool, code_root: Path, update_dtype: str = "default") -> dict:
    """`worker` in a fresh process on the engine under `code_root`."""
    from lerobot_modem.utils.bench import worker_result

    with tempfile.TemporaryDirectory(prefix="bench_online_") as tmp:
        env = {**os.environ, "PYTHONPATH": str(code_root), "TQDM_DISABLE": "1"}
        cmd = [sys.executable, str(Path(__file__).resolve()), "--worker", obs, "--episodes", str(episodes)]
        cmd += ["--update-dtype", update_dtype]
        cmd += ["--out", str(Path(tmp) / "run")] + (["--smoke"] if smoke else [])
        return worker_result(f"bench_online ({obs})", cmd, env, tmp, code_root)


def pooled(measured: list[dict]) -> dict:
    """Repeated measurements of one engine as one: steps over the summed time, each part's ms
    per step weighted by steps; the FLOP count of the last, the matmul peak averaged."""
    steps = sum(r["steps"] for r in measured)
    seconds = sum(r["steps"] / r["steps_per_s"] for r in measured)
    out = dict(measured[-1], steps=steps, steps_per_s=steps / seconds)
    out["ms_per_step"] = {
        part: sum(r["ms_per_step"][part] * r["steps"] for r in measured) / steps for part in COLUMNS
    }
    if "matmul_gflops" in out:
        out["matmul_gflops"] = sum(r["matmul_gflops"] for r in measured) / len(measured)
    return out


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--episodes", type=int, default=6, help="timed online episodes per measurement")
    parser.add_argument("--obs", default="pixels,state", help="comma-separated: pixels, state")
    parser.add_argument("--baseline", default=None, help="a commit whose engine is measured beside this one")
    parser.add_argument("--smoke", action="store_true")
    parser.add_argument(
        "--repeats",
        type=int,
        default=1,
        help="measure ours and the baseline this many times each, alternately, and pool them",
    )
    parser.add_argument(
        "--update-dtype",
        choices=("default", "auto", "float32", "bfloat16"),
        default="default",
        help="--policy.update_dtype of this checkout's runs ('default': the config's; the baseline "
        "keeps its own default)",
    )
    parser.add_argument("--worker", default=None, help=argparse.SUPPRESS)
    parser.add_argument("--out", default=None, help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.worker:
        result = worker(args.worker, args.episodes, args.smoke, Path(args.out), args.update_dtype)
        print("RESULT " + json.dumps(result), flush=True)
        return

    from lerobot_modem.utils.bench import commit_checkout, print_keys

    observations = [o.strip() for o in args.obs.split(",") if o.strip()]
    unknown = sorted(set(observations) - {"pixels", "state"})
    if unknown:
        parser.error(f"--obs: unknown {unknown}; expected pixels and/or state")
    if args.repeats < 1:
        parser.error(f"--repeats: expected >= 1, got {args.repeats}")
    episodes = 2 if args.smoke else args.episodes
    keys: dict[str, float] = {}
    runs: dict[str, list[dict]] = defaultdict(list)
    with contextlib.ExitStack() as stack:
        root = None
        if args.baseline and "pixels" in observations:
            root = stack.enter_context(commit_checkout(REPO, args.baseline))
        for _ in range(args.repeats):  # ours and the baseline alternately: drift hits both
            for obs in observations:
                runs[obs].append(measure(obs, episodes, args.smoke, REPO, args.update_dtype))
            if root is not None:
                runs["pixels_baseline"].append(measure("pixels", episodes, args.smoke, root))
    results = {name: pooled(measured) for name, measured in runs.items()}
    if args.repeats > 1:
        for name, measured in runs.items():
            print(f"{name}: steps/s per repeat " + ", ".join(f"{r['steps_per_s']:.2f}" for r in measured))
    print(f"{'':<22}{'steps/s':>9}" + "".join(f"{p + ' ms':>12}" for p in COLUMNS))
    for name, r in results.items():
        split = r["ms_per_step"]
        print(f"{name:<22}{r['steps_per_s']:>9.2f}" + "".join(f"{split[p]:>12.1f}" for p in COLUMNS))
    suffix = {"pixels": "64", "state": "state", "pixels_baseline": "64"}
    for name, r in results.items():
        prefix = "baseline_" if name.endswith("_baseline") else ""
        keys[f"{prefix}online_steps_per_s_{suffix[name]}"] = round(r["steps_per_s"], 3)
        for part in COLUMNS:
            keys[f"{prefix}online_{part}_ms_per_step_{suffix[name]}"] = r["ms_per_step"][part]
    for name, r in results.items():
        if "update_gflop" not in r:
            continue
        prefix = "baseline_" if name.endswith("_baseline") else ""
        achieved = r["update_gflop"] / (r["ms_per_step"]["update"] * 1e-3)  # UTD 1: one update per step
        # unrounded: print_keys keeps 4 significant digits, so the printed rate stays the printed
        # FLOPs over the printed time at any size (fixed decimals lost 2% at the smoke sizes)
        keys[f"{prefix}online_update_gflop_{suffix[name]}"] = r["update_gflop"]
        keys[f"{prefix}online_update_gflops_{suffix[name]}"] = achieved
        keys[f"{prefix}matmul_gflops_fp32_{suffix[name]}"] = r["matmul_gflops"]
        keys[f"{prefix}online_update_flop_efficiency_{suffix[name]}"] = achieved / r["matmul_gflops"]
    if "pixels_baseline" in results:
        keys["speedup_online_64"] = round(
            results["pixels"]["steps_per_s"] / results["pixels_baseline"]["steps_per_s"], 3
        )
        keys["baseline_commit"] = args.baseline
    keys["update_bf16"] = max(results[obs]["update_bf16"] for obs in observations)  # 1: ours updated in bf16
    print_keys(keys)


if __name__ == "__main__":
    main()
