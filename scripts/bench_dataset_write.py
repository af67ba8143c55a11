"""The online dataset's write per episode, as the run grows: time and `datasets` cache, in one run.

The online engine writes each episode to the online LeRobotDataset through
`EpisodeDatasetWriter.write_episode` (a staging copy, LeRobot's resume / save / finalize, an
atomic swap). A write whose cost grows with the episodes already written turns into minutes per
episode on a robot run of thousands; this measures the write at the start and at the end of a run
of `--episodes` episodes (64 px camera, the quickstart's state and action sizes), and how much
the `datasets` Arrow cache (`HF_DATASETS_CACHE`, a temporary folder here) grew per episode.

`--baseline <commit>` measures that commit's writer the same way in the same run (a git worktree
of it, this checkout's venv), ours and the baseline alternately with `--repeats`.

    python scripts/bench_dataset_write.py                          # 200 episodes of 50 frames
    python scripts/bench_dataset_write.py --baseline 693fda1       # ... and the old writer beside it
    python scripts/bench_dataset_write.py --smoke                  # tiny: checks the script only

Ends with key=value lines: dataset_write_s_first (median of the first `--window` writes),
dataset_write_s_last (median of the last `--window`), dataset_write_growth (their ratio: 1 =
a constant cost per episode), dataset_cache_kb_per_episode; with a baseline the same keys
prefixed `baseline_`, and speedup_dataset_write_last (the baseline's last writes over ours).
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import statistics
import sys
import tempfile
import time
from collections import defaultdict
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
KEY = "observation.images.right"


def worker(episodes: int, frames: int, size: int, out_dir: Path) -> dict:
    """Write `episodes` episodes with the writer of the code on sys.path; seconds per write and
    the cache's size after each."""
    import numpy as np

    import lerobot_modem
    from lerobot_modem.datasets import dataset_features, step_frame
    from lerobot_modem.online.dataset_sync import EpisodeDatasetWriter

    cache = Path(os.environ["HF_DATASETS_CACHE"])
    writer = EpisodeDatasetWriter(
        out_dir / "online",
        "bench/online",
        dataset_features({KEY: (size, size, 3)}, 23, 5),
        12.5,
        "franka_sim",
    )
    rng = np.random.default_rng(0)
    seconds, cache_kb = [], []
    for episode in range(episodes):
        batch = [  # fresh frames: LeRobot's add_frame takes the task out of each
            step_frame(
                {KEY: rng.integers(0, 256, (size, size, 3), np.uint8)},
                rng.standard_normal(23).astype(np.float32),
                rng.uniform(-1, 1, 5).astype(np.float32),
                0.0,
                t == frames - 1,
                {"is_success": False, "safety_violation": False},
                "model",
                "push",
            )
            for t in range(frames)
        ]
        start = time.perf_counter()
        total = writer.write_episode(batch)
        seconds.append(time.perf_counter() - start)
        if total != episode + 1:
            raise RuntimeError(f"write_episode returned {total} episodes after {episode + 1}")
        cache_kb.append(sum(p.stat().st_size for p in cache.rglob("*") if p.is_file()) / 1024)
    return {"seconds": seconds, "cache_kb": cache_kb, "code": str(Path(lerobot_modem.__file__).parents[1])}


def measure(episodes: int, frames: int, size: int, code_root: Path) -> dict:
    """`worker` in a fresh process on the writer under `code_root`, with its own cache."""
    from lerobot_modem.utils.bench import worker_result

    with tempfile.TemporaryDirectory(prefix="bench_dataset_write_") as tmp:
        env = {**os.environ, "PYTHONPATH": str(code_root), "HF_DATASETS_CACHE": str(Path(tmp) / "cache")}
        env.update(HF_HUB_OFFLINE="1", TQDM_DISABLE="1", HF_DATASETS_DISABLE_PROGRESS_BARS="1")
        cmd = [sys.executable, str(Path(__file__).resolve()), "--worker", "--out", str(Path(tmp) / "run")]
        cmd += ["--episodes", str(episodes), "--frames", str(frames), "--size", str(size)]
        return worker_result("bench_dataset_write", cmd, env, tmp, code_root)


def summary(measured: list[dict], window: int) -> dict[str, float]:
    """Repeats pooled: medians over the first / last `window` writes of all repeats."""
    first = statistics.median(s for r in measured for s in r["seconds"][:window])
    last = statistics.median(s for r in measured for s in r["seconds"][-window:])
    growth_kb = statistics.mean(r["cache_kb"][-1] / len(r["cache_kb"]) for r in measured)
    return {
        "dataset_write_s_first": first,
        "dataset_write_s_last": last,
        "dataset_write_growth": last / first,
        "dataset_cache_kb_per_episode": growth_kb,
    }


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--episodes", type=int, default=200, help="episodes written per measurement")
    parser.add_argument("--frames", type=int, default=50, help="frames per episode")
    parser.add_argument("--size", type=int, default=64, help="camera image side in pixels")
    parser.add_argument("--window", type=int, default=20, help="writes in the first / last median")
    parser.add_argument("--baseline", default=None, help="a commit whose writer is measured beside this one")
    parser.add_argument("--repeats", type=int, default=1, help="measurements of each writer, alternately")
    parser.add_argument("--smoke", action="store_true")
    parser.add_argument("--worker", action="store_true", help=argparse.SUPPRESS)
    parser.add_argument("--out", default=None, help=argparse.SUPPRESS)
    args = parser.parse_args()
    for name in ("episodes", "frames", "size", "window", "repeats"):
        if getattr(args, name) < 1:
            parser.error(f"--{name}: expected >= 1, got {getattr(args, name)}")
    if args.worker:
        print(
            "RESULT " + json.dumps(worker(args.episodes, args.frames, args.size, Path(args.out))), flush=True
        )
        return
    if args.smoke:
        args.episodes, args.frames, args.size, args.window = 6, 3, 16, 2
    if 2 * args.window > args.episodes:
        parser.error(f"--window: expected <= episodes / 2 = {args.episodes // 2}, got {args.window}")

    from lerobot_modem.utils.bench import commit_checkout, print_keys

    runs: dict[str, list[dict]] = defaultdict(list)
    with contextlib.ExitStack() as stack:
        roots = {"ours": REPO}
        if args.baseline:
            roots["baseline"] = stack.enter_context(commit_checkout(REPO, args.baseline))
        for _ in range(args.repeats):  # alternately: a VM's drift hits both alike
            for name, root in roots.items():
                runs[name].append(measure(args.episodes, args.frames, args.size, root))
    results = {name: summary(measured, args.window) for name, measured in runs.items()}
    marks = sorted(
        {0, args.episodes - 1} | set(range(args.window - 1, args.episodes, max(1, args.episodes // 8)))
    )
    print(f"{'episode':>8}" + "".join(f"{name + ' s':>14}{name + ' cache MB':>20}" for name in runs))
    for i in marks:
        row = "".join(
            f"{statistics.median(r['seconds'][i] for r in runs[name]):>14.3f}"
            f"{statistics.mean(r['cache_kb'][i] for r in runs[name]) / 1024:>20.1f}"
            for name in runs
        )
        print(f"{i + 1:>8}{row}")
    keys: dict[str, float | int | str] = {}
    for name, values in results.items():
        prefix = "baseline_" if name == "baseline" else ""
        keys.update({prefix + key: value for key, value in values.items()})
    if "baseline" in results:
        keys["speedup_dataset_write_last"] = (
            results["baseline"]["dataset_write_s_last"] / results["ours"]["dataset_write_s_last"]
        )
        keys["baseline_commit"] = args.baseline
    keys["dataset_write_episodes"] = args.episodes
    print_keys(keys)


if __name__ == "__main__":
    main()
