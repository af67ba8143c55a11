"""Replay memory and sampling speed at the paper's scale: 2 cameras x 224 px RGB-D, frame stack 2.

Fills an on-disk replay (the online engine's layout: uint8 frames in memory-mapped files) with
`--steps` steps in 100-step episodes, then samples PER batches of 256 windows (H=5) as the
online engine does, and prints the process's RSS (anonymous = private RAM, file = evictable page
cache of the mapped frames) and samples per second, next to the model update those batches feed.

At 200k steps the frames take 80 GB of disk (the official code holds them in 80+ GB of RAM).
With `--sparse`, only every 10th episode's frames are written and the rest are file holes (same
addressing, paging and sampling work, no disk); the output says which was used.

    python scripts/bench_replay.py --steps 200000 --sparse --dir /tmp/replay_bench
    python scripts/bench_replay.py --smoke
"""

from __future__ import annotations

import argparse
import shutil
import time
from pathlib import Path

import numpy as np

from lerobot_modem.online.replay import Episode, EpisodeReplay
from lerobot_modem.utils.bench import median_ms, print_keys


def rss_gb() -> tuple[float, float, float]:
    """(total, anonymous, file-backed) resident set of this process in GB (Linux)."""
    fields = {}
    for line in Path("/proc/self/status").read_text().splitlines():
        key, _, value = line.partition(":")
        if key in ("VmRSS", "RssAnon", "RssFile"):
            fields[key] = int(value.split()[0]) / 1024**2
    return fields.get("VmRSS", 0.0), fields.get("RssAnon", 0.0), fields.get("RssFile", 0.0)


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--steps", type=int, default=200_000)
    parser.add_argument("--size", type=int, default=224)
    parser.add_argument("--dir", default="outputs/replay_bench")
    parser.add_argument("--sparse", action="store_true", help="write the frames of every 10th episode only")
    parser.add_argument("--batches", type=int, default=20)
    parser.add_argument("--update-ms", type=float, default=None, help="model update time to compare with")
    parser.add_argument("--smoke", action="store_true")
    args = parser.parse_args()
    steps, size, batches = (2000, 32, 3) if args.smoke else (args.steps, args.size, args.batches)
    episode_len, horizon, frames = 100, 5, 2

    directory = Path(args.dir)
    shutil.rmtree(directory, ignore_errors=True)
    keys = [
        "observation.images.left",
        "observation.images.left_depth",
        "observation.images.right",
        "observation.images.right_depth",
    ]
    shapes = {k: (size, size, 1 if k.endswith("_depth") else 3) for k in keys}
    frame_bytes = steps * sum(int(np.prod(s)) for s in shapes.values())
    free = shutil.disk_usage(directory.parent if directory.parent.exists() else ".").free
    needed = frame_bytes / (10 if args.sparse else 1)
    if needed > 0.9 * free:
        raise SystemExit(
            f"--steps {steps}: the frames need {needed / 1e9:.0f} GB of disk, {free / 1e9:.0f} GB are free; "
            "use --sparse or fewer steps"
        )
    replay = EpisodeReplay(shapes, 23, 6, steps, horizon, frames, directory=directory, latent_dim=50)
    rng = np.random.default_rng(0)
    frame = {k: rng.integers(0, 255, (episode_len, *s), dtype=np.uint8) for k, s in shapes.items()}
    t0 = time.perf_counter()
    for i in range(steps // episode_len):
        real = not args.sparse or i % 10 == 0
        episode = Episode(
            images={k: v if real else np.zeros_like(v) for k, v in frame.items()},
            state=rng.standard_normal((episode_len, 23), dtype=np.float32),
            action=rng.uniform(-1, 1, (episode_len, 6)).astype(np.float32),
            reward=(rng.random(episode_len) > 0.8).astype(np.float32),
        )
        if real:
            replay.add_episode(episode)
        else:
            # Same bookkeeping as add_episode, but leave the frame rows as file holes.
            rows = slice(replay.size, replay.size + episode_len)
            replay.state[rows], replay.action[rows], replay.reward[rows] = (
                episode.state,
                episode.action,
                episode.reward,
            )
            replay.episode_start[rows] = replay.size
            replay.priority[replay.size : replay.size + episode_len - horizon] = replay.max_priority
            replay.size += episode_len
            replay.num_episodes += 1
    fill_s = time.perf_counter() - t0
    replay.flush()

    def sample() -> None:
        arrays, starts, _ = replay.sample(256, rng)
        replay.update_priorities(starts, rng.random(256) + 0.1)

    sample_ms = median_ms(sample, batches, warmup=2)
    total, anon, file_backed = rss_gb()
    samples_per_s = 256 / (sample_ms * 1e-3)
    print(
        f"\nreplay: {steps} steps, 2 cameras x {size} px RGB-D, frame stack {frames}, H={horizon}; frames on disk "
        f"{frame_bytes / 1e9:.1f} GB ({'sparse: every 10th episode written' if args.sparse else 'all written'}); "
        f"filled in {fill_s:.0f} s"
    )
    print(f"RSS {total:.2f} GB (anonymous {anon:.2f} GB, file-backed page cache {file_backed:.2f} GB)")
    print(f"sampling: {sample_ms:.1f} ms per batch of 256 windows = {samples_per_s:.0f} samples/s")
    keys_out = {
        "replay_rss_gb_200k" if steps == 200_000 else f"replay_rss_gb_{steps}": total,
        "replay_anon_rss_gb": anon,
    }
    keys_out["replay_samples_per_s"] = samples_per_s
    keys_out["replay_sample_ms"] = sample_ms
    if args.update_ms:
        print(
            f"the update it feeds: {args.update_ms:.0f} ms -> sampling is {args.update_ms / sample_ms:.1f}x faster"
        )
        keys_out["update_ms"] = args.update_ms
    print()
    print_keys(keys_out)
    shutil.rmtree(directory, ignore_errors=True)


if __name__ == "__main__":
    main()
