"""Replay memory and sampling speed at the paper's scale, next to the model update it feeds, in one run.

Scale: 2 cameras (left, right) x 224 px RGB-D (depth as `<cam>_depth`, 1 channel), frame stack 2,
H=5, batch 256, 23-D proprioception, 6-D action. Steps:

1. Fill an on-disk replay (the online engine's layout: uint8 frames in memory-mapped files) with
   `--steps` steps in 100-step episodes. The engine samples after every episode (its updates run
   between episodes), and a sample releases the frame pages it mapped; the fill does the same
   with a 1-window sample per episode, so the RSS below is the one of an online run.
2. Sample `--batches` PER batches of 256 windows as the engine does (sample + priority update).
   The replay's RSS is the largest seen after the fill and after each sample, measured before
   any model exists: the update's activations are not the replay's memory.
3. Build a MoDem-V2 world-model policy at the same scale (paper defaults, CPU), convert sampled
   windows to its training batch exactly as the engine does (`replay_batch`, the preprocessor,
   PER weights, cached BC latents), and time the update on that batch (forward, backward,
   grad-norm clip, Adam, EMA; 1 warmup + `--updates`, best of), then print how many times faster
   sampling is than that update, and the process's peak RSS including the update.

At 200k steps the frames take 80 GB of disk (the official code holds them in 80+ GB of RAM).
With `--sparse`, only every 10th episode's frames are written and the rest are file holes (same
addressing, paging and sampling work, ~8 GB of disk); the output says which was used.
Ends with key=value lines.

    python scripts/bench_replay.py --steps 200000 --sparse --dir /tmp/replay_bench
    python scripts/bench_replay.py --smoke     # tiny sizes: checks the script, not the numbers
"""

from __future__ import annotations

import argparse
import os
import shutil
import statistics
import time
from pathlib import Path

os.environ.setdefault("HF_HUB_OFFLINE", "1")

import numpy as np  # noqa: E402
import torch  # noqa: E402

from lerobot_modem.online.engine import replay_batch  # noqa: E402
from lerobot_modem.online.replay import Episode, EpisodeReplay  # noqa: E402
from lerobot_modem.policy import make_modem_v2_pre_post_processors  # noqa: E402
from lerobot_modem.policy.presets import visual_features  # noqa: E402
from lerobot_modem.utils.bench import print_keys, update_step, world_model_policy  # noqa: E402

CAMERAS, STATE, ACTION_DIM, EPISODE_LEN = ("left", "right"), 23, 6, 100


def proc_status_gb(*names: str) -> dict[str, float]:
    """Fields of /proc/self/status (kB) in GB (Linux)."""
    fields = {}
    for line in Path("/proc/self/status").read_text().splitlines():
        key, _, value = line.partition(":")
        if key in names:
            fields[key] = int(value.split()[0]) / 1024**2
    return fields


def rss_gb() -> tuple[float, float, float]:
    """(total, anonymous, file-backed) resident set of this process in GB."""
    f = proc_status_gb("VmRSS", "RssAnon", "RssFile")
    return f.get("VmRSS", 0.0), f.get("RssAnon", 0.0), f.get("RssFile", 0.0)


def fill(replay: EpisodeReplay, shapes: dict, steps: int, sparse: bool, rng: np.random.Generator) -> None:
    """`steps` steps in 100-step episodes, each followed by a 1-window sample (see the docstring)."""
    horizon = replay.horizon
    frame = {k: rng.integers(0, 255, (EPISODE_LEN, *s), dtype=np.uint8) for k, s in shapes.items()}
    for i in range(steps // EPISODE_LEN):
        real = not sparse or i % 10 == 0
        episode = Episode(
            images={k: v if real else np.zeros_like(v) for k, v in frame.items()},
            state=rng.standard_normal((EPISODE_LEN, STATE), dtype=np.float32),
            action=rng.uniform(-1, 1, (EPISODE_LEN, ACTION_DIM)).astype(np.float32),
            reward=(rng.random(EPISODE_LEN) > 0.8).astype(np.float32),
        )
        if real:
            replay.add_episode(episode)
        else:
            # Same bookkeeping as add_episode, but leave the frame rows as file holes.
            rows = slice(replay.size, replay.size + EPISODE_LEN)
            replay.state[rows], replay.action[rows], replay.reward[rows] = (
                episode.state,
                episode.action,
                episode.reward,
            )
            replay.episode_start[rows] = replay.size
            replay.priority[replay.size : replay.size + EPISODE_LEN - horizon] = replay.max_priority
            replay.size += EPISODE_LEN
            replay.num_episodes += 1
        replay.sample(1, rng)
    replay.flush()


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--steps", type=int, default=200_000)
    parser.add_argument("--size", type=int, default=224)
    parser.add_argument("--dir", default="outputs/replay_bench")
    parser.add_argument(
        "--sparse",
        action="store_true",
        help="write the frames of every 10th episode only (the others are file holes: no disk)",
    )
    parser.add_argument("--batch", type=int, default=256, help="windows per batch (sampling and update)")
    parser.add_argument("--batches", type=int, default=20, help="timed sampling batches")
    parser.add_argument("--updates", type=int, default=2, help="timed model updates (after 1 warmup)")
    parser.add_argument("--smoke", action="store_true", help="tiny sizes, to test the script itself")
    args = parser.parse_args()
    if args.smoke:
        steps, size, batch, batches, updates = 2000, 32, 16, 3, 1
    else:
        steps, size, batch, batches, updates = args.steps, args.size, args.batch, args.batches, args.updates
    horizon, frames = 5, 2

    directory = Path(args.dir)
    shutil.rmtree(directory, ignore_errors=True)
    inputs, outputs = visual_features(CAMERAS, size, True, STATE, ACTION_DIM)
    shapes = {
        k: (f.shape[1], f.shape[2], f.shape[0])
        for k, f in inputs.items()
        if k.startswith("observation.images.")
    }
    frame_bytes = steps * sum(int(np.prod(s)) for s in shapes.values())
    free = shutil.disk_usage(directory.parent if directory.parent.exists() else ".").free
    needed = frame_bytes / (10 if args.sparse else 1)
    if needed > 0.9 * free:
        raise SystemExit(
            f"--steps {steps}: the frames need {needed / 1e9:.0f} GB of disk, {free / 1e9:.0f} GB are free; "
            "use --sparse or fewer steps"
        )
    print(
        f"replay: {steps} steps, {len(CAMERAS)} cameras x {size} px RGB-D, frame stack {frames}, H={horizon}, "
        f"batch {batch}; torch threads {torch.get_num_threads()}"
    )
    print(
        "frames: "
        + (
            "sparse: every 10th episode written, the others are file holes (same addressing, paging "
            f"and sampling work; {needed / 1e9:.1f} GB of disk)"
            if args.sparse
            else f"all written ({needed / 1e9:.1f} GB of disk)"
        ),
        flush=True,
    )
    baseline = rss_gb()[0]  # the interpreter, torch and lerobot, before the replay exists
    replay = EpisodeReplay(shapes, STATE, ACTION_DIM, steps, horizon, frames, directory=directory)
    rng = np.random.default_rng(0)
    try:
        t0 = time.perf_counter()
        fill(replay, shapes, steps, args.sparse, rng)
        fill_s = time.perf_counter() - t0
        after_fill = rss_gb()

        # --- replay alone: sampling time and RSS, before any model exists ----------------------
        sample_s, peak = [], after_fill
        for _ in range(2 + batches):  # 2 untimed warmups
            start = time.perf_counter()
            arrays, starts, weights = replay.sample(batch, rng)
            replay.update_priorities(starts, rng.random(batch) + 0.1)
            sample_s.append(time.perf_counter() - start)
            now = rss_gb()
            peak = max(peak, now)
        del arrays
        sample_ms, sample_median_ms = min(sample_s[2:]) * 1e3, statistics.median(sample_s[2:]) * 1e3
        replay_rss, replay_anon, replay_file = peak

        # --- the update these batches feed ------------------------------------------------------
        rows = slice(0, replay.size)
        state_stats = {
            "mean": torch.from_numpy(replay.state[rows].mean(0)),
            "std": torch.from_numpy(replay.state[rows].std(0)),
        }
        stats = {"observation.state": state_stats}
        policy = world_model_policy(inputs, outputs, "modem_v2", args.smoke, dataset_stats=stats)
        pre, _ = make_modem_v2_pre_post_processors(policy.config, dataset_stats=stats)
        image_keys = policy.config.used_image_keys

        def feed() -> tuple[dict[str, torch.Tensor], np.ndarray, np.ndarray]:
            """A sampled batch as the engine hands it to the update."""
            arrays, starts, weights = replay.sample(batch, rng)
            return pre(replay_batch(arrays, image_keys)), starts, weights

        feed_s = []
        for _ in range(1 + min(batches, 5)):  # 1 untimed warmup
            start = time.perf_counter()
            data, starts, weights = feed()
            feed_s.append(time.perf_counter() - start)
            del data
        feed_ms = min(feed_s[1:]) * 1e3

        data, starts, weights = feed()
        step = update_step(policy, data, weights, warmup=False)
        update_s = []
        for i in range(1 + updates):  # 1 untimed warmup
            start = time.perf_counter()
            replay.update_priorities(starts, step().priorities)
            if i:
                update_s.append(time.perf_counter() - start)
        update_ms = min(update_s) * 1e3
        peak_with_update = proc_status_gb("VmHWM").get("VmHWM", 0.0)
    finally:
        shutil.rmtree(directory, ignore_errors=True)

    frames_gb = frame_bytes / 1024**3
    samples_per_s = batch / (sample_ms * 1e-3)
    print(
        f"filled in {fill_s:.0f} s; RSS before the replay existed (interpreter + imports) {baseline:.2f} GiB, "
        f"after the fill {after_fill[0]:.2f} GiB"
    )
    print(
        f"replay RSS (largest after the fill and after each of {2 + batches} samples; measured BEFORE the "
        f"model is built): {replay_rss:.2f} GiB (anonymous {replay_anon:.2f} GiB, file-backed page cache "
        f"{replay_file:.2f} GiB) = {replay_rss / frames_gb:.3g} of the {frames_gb:.3g} GiB ({frame_bytes / 1e9:.3g} GB) of "
        "frames the official code holds in RAM"
    )
    print(
        f"sampling: {sample_ms:.1f} ms per batch of {batch} windows (best of {batches}; median "
        f"{sample_median_ms:.1f} ms) = {samples_per_s:.0f} samples/s"
    )
    print(
        f"feeding (sample + uint8 -> float tensors + preprocessor + PER weights + BC latents): {feed_ms:.1f} ms "
        f"per batch (best of {len(feed_s) - 1})"
    )
    print(
        f"the update it feeds: MoDem-V2 world-model update on a replay batch of {batch} ({len(CAMERAS)} x {size} px "
        f"RGB-D, frame stack {frames}, H={horizon}{', smoke network sizes' if args.smoke else ', paper config'}; "
        f"forward, backward, clip, Adam, EMA): {update_ms:.0f} ms (best of {updates} after 1 warmup)"
    )
    print(
        f"sampling is {update_ms / sample_ms:.1f}x faster than the update it feeds "
        f"(sampling + conversion to the training batch: {update_ms / feed_ms:.1f}x)"
    )
    print(
        f"peak RSS of the whole run including the update: {peak_with_update:.2f} GiB (the update's batch and "
        "activations, not replay memory)\n"
    )
    print_keys(
        {
            "replay_rss_gb_200k" if steps == 200_000 else f"replay_rss_gb_{steps}": replay_rss,
            "replay_anon_rss_gb": replay_anon,
            "baseline_rss_gb": baseline,
            "replay_rss_fraction_of_frames": replay_rss / frames_gb,
            "replay_samples_per_s": samples_per_s,
            "replay_sample_ms": sample_ms,
            "feed_ms": feed_ms,
            "update_ms": update_ms,
            "sampling_speedup_over_update": update_ms / sample_ms,
            "peak_rss_gb_with_update": peak_with_update,
            "sparse": int(args.sparse),
        }
    )


if __name__ == "__main__":
    main()
