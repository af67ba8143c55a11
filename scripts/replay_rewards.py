"""Where the rewards of a run's training data change: what its learned reward could learn from.

A sparse reward "solved after the action" changes at two kinds of step: an entry (the action
brought the task to solved) and an exit (the action ended it, e.g. pushed the block through the
goal). A reward model learns what an exit costs only from exits in its data. This counts, per
data source of an online run (the demos and the agent's own replay, as of one checkpoint), the
episodes, rewarded steps, episodes with any reward, entries, exits and episodes that end
rewarded.

    python scripts/replay_rewards.py <run> [--checkpoint 000008000]

<run> is a run folder of `lerobot-modem-train` / `lerobot-modem-compare` (its `replay/`,
`checkpoints/<step>/training_state/` and `demos/`). The online rows are read from the replay's
on-disk reward file up to the checkpoint's length; the demos from their LeRobot dataset's
`next.reward`, through the engine's demo reader (`online.demos`). Keys (per source `demos` / `online`): <source>_episodes, <source>_rewarded_steps,
<source>_rewarded_episodes, <source>_entries, <source>_exits, <source>_end_rewarded.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

from lerobot_modem.utils.bench import print_keys


def reward_edges(reward: np.ndarray, episode_start: np.ndarray) -> dict[str, int]:
    """reward (N,) per row, episode_start (N,) the first row of each row's episode -> counts.

    An entry is a rewarded step whose previous step in the episode was not (or the episode's first
    step); an exit is an unrewarded step whose previous step was rewarded."""
    reward, episode_start = np.asarray(reward, dtype=np.float64), np.asarray(episode_start)
    if reward.shape != episode_start.shape or reward.ndim != 1:
        raise ValueError(
            f"reward {reward.shape} and episode_start {episode_start.shape}: expected one per row"
        )
    rows = np.arange(len(reward))
    if np.any(episode_start > rows) or np.any(episode_start < 0):
        raise ValueError("episode_start: expected each row's episode to start at or before the row")
    on = reward > 0
    first = episode_start == rows
    prev_on = np.concatenate([[False], on[:-1]]) & ~first
    last = np.concatenate([first[1:], [True]])
    starts = np.flatnonzero(first)
    rewarded_episodes = int(np.add.reduceat(on, starts).astype(bool).sum()) if len(starts) else 0
    return {
        "episodes": int(first.sum()),
        "rewarded_steps": int(on.sum()),
        "rewarded_episodes": rewarded_episodes,
        "entries": int((on & ~prev_on).sum()),
        "exits": int((~on & prev_on).sum()),
        "end_rewarded": int((on & last).sum()),
    }


def online_rows(run: Path, checkpoint: str) -> tuple[np.ndarray, np.ndarray]:
    state_file = run / "checkpoints" / checkpoint / "training_state" / "replay_online.npz"
    reward_file = run / "replay" / "reward.bin"
    for path in (state_file, reward_file):
        if not path.is_file():
            raise FileNotFoundError(f"{path}: not found (is {run} a run folder with an on-disk replay?)")
    state = np.load(state_file)
    size = int(state["size"])
    reward = np.fromfile(reward_file, dtype=np.float32)
    if len(reward) < size:
        raise ValueError(f"{reward_file}: {len(reward)} rows, the checkpoint's replay has {size}")
    return reward[:size], np.asarray(state["episode_start"])[:size]


def demo_rows(run: Path) -> tuple[np.ndarray, np.ndarray]:
    """The rewards of the run's demos and each row's episode start, read as the engine reads them."""
    from lerobot_modem.online.demos import open_episode_dataset, read_episodes

    ds = open_episode_dataset("local/demos", run / "demos", [])
    episodes = read_episodes(ds, [], ds.meta.total_episodes)
    lengths = [len(e) for e in episodes]
    starts = np.concatenate([[0], np.cumsum(lengths)[:-1]]).astype(np.int64)
    return np.concatenate([e.reward for e in episodes]), np.repeat(starts, lengths)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("run", type=Path, help="the run folder")
    parser.add_argument("--checkpoint", default="last", help="checkpoint folder name (default: last)")
    args = parser.parse_args(argv)
    try:
        sources = {"demos": demo_rows(args.run), "online": online_rows(args.run, args.checkpoint)}
    except (FileNotFoundError, ValueError) as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    counts = {name: reward_edges(*rows) for name, rows in sources.items()}
    for name, c in counts.items():
        print(f"{name}: " + ", ".join(f"{k} {v}" for k, v in c.items()))
    print_keys({f"{name}_{key}": value for name, c in counts.items() for key, value in c.items()})
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
