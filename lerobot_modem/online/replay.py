"""Episodic replay with prioritized sampling of H-step windows (MoDem-V2's demo and online data).

Why our own and not torchrl's prioritized slice sampler: torchrl is not a dependency of LeRobot
0.6 and pins torch versions of its own; what MoDem-V2 needs is small — windows that never cross an
episode boundary, frame stacks that repeat the first frame at an episode start, PER over window
starts — and fits in one vectorised numpy file. Sampling is O(N) per batch (a cumulative sum over
the priorities), about a millisecond at 200k steps, far below the model update it feeds.

Storage follows LeRobot's row convention (row t = o_t, a_t, r_t = reward after a_t). Frames are
uint8; with a `directory` they live in `np.memmap` files (disk-backed, only touched pages are
resident), so long visual runs do not need the 80+ GB of RAM of the official buffer. The replay
is append-only: a checkpoint stores its length and priorities (`state_dict`), and a resumed run
reopens the files and drops whatever was appended after the checkpoint.
"""

from __future__ import annotations

import mmap
from dataclasses import dataclass
from pathlib import Path

import numpy as np


@dataclass
class Episode:
    """One episode, one row per control step. images[key]: (T, H, W, C) uint8."""

    images: dict[str, np.ndarray]
    state: np.ndarray  # (T, D) float32
    action: np.ndarray  # (T, A) float32
    reward: np.ndarray  # (T,) float32
    env_state: np.ndarray | None = None  # (T, E) float32: `observation.environment_state`, if any
    success: bool = False  # the episode's success (ours: solved at its last step); demos: True

    def __len__(self) -> int:
        return len(self.action)


class EpisodeReplay:
    """Append-only episodic storage + PER over the starts of (frame_stack - 1 + H + 1)-row windows.

    A row t is a valid window start when its H actions and H + 1 observations lie in its own
    episode (t + H <= last row); the last H rows of every episode are never sampled as starts.
    """

    def __init__(
        self,
        image_shapes: dict[str, tuple[int, int, int]],
        state_dim: int,
        action_dim: int,
        capacity: int,
        horizon: int,
        frame_stack: int,
        directory: str | Path | None = None,
        alpha: float = 0.6,
        beta: float = 0.4,
        env_state_dim: int = 0,
        bc_feature_shape: tuple[int, ...] | None = None,
        discount: float = 0.95,
    ) -> None:
        if capacity <= 0:
            raise ValueError(f"capacity: expected > 0 steps, got {capacity}")
        if not 0.0 < discount <= 1.0:
            raise ValueError(f"discount: expected a float in (0, 1], got {discount}")
        self.discount = float(discount)
        self.capacity, self.horizon, self.frame_stack = int(capacity), int(horizon), int(frame_stack)
        self.alpha, self.beta = float(alpha), float(beta)
        self.directory = Path(directory) if directory is not None else None
        self.images = {
            k: self._array(f"images_{i}", (capacity, *s), np.uint8)
            for i, (k, s) in enumerate(image_shapes.items())
        }
        self.image_keys = list(image_shapes)
        self.state = self._array("state", (capacity, state_dim), np.float32)
        # privileged object state (state mode); None when the observations carry none
        self.env_state = (
            self._array("env_state", (capacity, env_state_dim), np.float32) if env_state_dim else None
        )
        self.action = self._array("action", (capacity, action_dim), np.float32)
        self.reward = self._array("reward", (capacity,), np.float32)
        # each row's episode succeeded (what a pull towards successful actions reads)
        self.success = self._array("success", (capacity,), np.bool_)
        # G_t = sum_k discount^k r_{t+k} to the episode's end (the critics' `value_floor`). Kept in
        # memory and derived from the stored rewards, so a resumed replay recomputes it.
        self.return_to_go = np.zeros(capacity, dtype=np.float32)
        # The frozen BC encoder's camera parts of every row's frame stack under every random
        # shift (ModemV2Policy.bc_camera_features), filled by the engine when a row is stored.
        self.bc_features = (
            None
            if bc_feature_shape is None
            else self._array("bc_features", (capacity, *bc_feature_shape), np.float32)
        )
        self.episode_start = np.zeros(capacity, dtype=np.int64)  # first row of each row's episode
        self.priority = np.zeros(capacity, dtype=np.float64)  # 0 = not a valid window start
        self.size = 0
        self.num_episodes = 0

    def _array(self, name: str, shape: tuple[int, ...], dtype) -> np.ndarray:
        if self.directory is None:
            return np.zeros(shape, dtype=dtype)
        self.directory.mkdir(parents=True, exist_ok=True)
        path = self.directory / f"{name}.bin"
        if not path.exists():
            return np.memmap(path, dtype=dtype, mode="w+", shape=shape)
        # An existing file (a resumed run) keeps its rows; a run extended to more steps grows it
        # (rows are contiguous from the start, so growing at the end keeps every stored row).
        size = int(np.prod(shape)) * np.dtype(dtype).itemsize
        if path.stat().st_size != size:
            with path.open("r+b") as f:
                f.truncate(size)
        return np.memmap(path, dtype=dtype, mode="r+", shape=shape)

    def __len__(self) -> int:
        return self.size

    @property
    def num_valid(self) -> int:
        return int(np.count_nonzero(self.priority[: self.size]))

    @property
    def max_priority(self) -> float:
        """The priority new windows get: the largest priority stored now (1 in an empty replay),
        as the official buffer does. Not a running max: one early outlier TD error must not give
        every later episode a priority no stored window has any more."""
        stored = self.priority[: self.size]
        return float(stored.max()) if self.size and stored.max() > 0 else 1.0

    def add_episode(self, episode: Episode) -> None:
        """Append an episode; its window starts get the current max priority (new data first)."""
        n = len(episode)
        if n <= self.horizon:
            raise ValueError(f"episode: needs more than horizon={self.horizon} steps, got {n}")
        if self.size + n > self.capacity:
            raise ValueError(f"replay capacity {self.capacity} exceeded ({self.size} + {n} steps)")
        if set(episode.images) != set(self.image_keys):
            raise ValueError(f"episode images: expected keys {self.image_keys}, got {sorted(episode.images)}")
        if (episode.env_state is None) != (self.env_state is None):
            raise ValueError(
                "episode env_state: expected "
                + ("none" if self.env_state is None else f"(T, {self.env_state.shape[1]}) values")
                + f", got {None if episode.env_state is None else episode.env_state.shape}"
            )
        rows = slice(self.size, self.size + n)
        for key, frames in episode.images.items():
            if frames.shape[1:] != self.images[key].shape[1:] or frames.dtype != np.uint8:
                raise ValueError(
                    f"episode images['{key}']: expected uint8 frames {self.images[key].shape[1:]}, "
                    f"got {frames.dtype} {frames.shape[1:]}"
                )
            self.images[key][rows] = frames
        self.state[rows] = episode.state
        if self.env_state is not None:
            self.env_state[rows] = episode.env_state
        self.action[rows] = episode.action
        self.reward[rows] = episode.reward.reshape(-1)
        self.success[rows] = bool(episode.success)
        self.return_to_go[rows] = discounted_returns(self.reward[rows], self.discount)
        self.episode_start[rows] = self.size
        self.priority[rows] = 0.0
        self.priority[self.size : self.size + n - self.horizon] = self.max_priority
        self.size += n
        self.num_episodes += 1

    def sample(
        self, batch_size: int, rng: np.random.Generator, uniform: bool = False
    ) -> tuple[dict[str, np.ndarray], np.ndarray, np.ndarray]:
        """Windows starting at rows drawn with P ~ p^alpha (or uniformly over valid starts).

        Returns (arrays, start rows, importance weights (N P)^-beta / max). Arrays:
        images[key] (B, F-1+H+1, H, W, C) uint8, state (B, F-1+H+1, D), action (B, H, A),
        reward (B, H), success (B,) bool: the window's episode succeeded, return (B, H): each
        step's discounted return to its episode's end."""
        valid = self.priority[: self.size]
        if not np.any(valid > 0):
            raise ValueError("replay: no complete window to sample yet")
        p = (valid > 0).astype(np.float64) if uniform else np.where(valid > 0, valid, 0.0) ** self.alpha
        cdf = np.cumsum(p)
        starts = np.searchsorted(cdf, rng.random(batch_size) * cdf[-1], side="right")
        starts = np.minimum(starts, self.size - 1)
        probs = p[starts] / cdf[-1]
        weights = (self.num_valid * probs) ** (-self.beta)
        weights = weights / weights.max()
        window = self.window(starts)
        self._release_frame_pages()
        return window, starts, weights.astype(np.float32)

    def sample_observations(self, batch_size: int, rng: np.random.Generator) -> dict[str, np.ndarray]:
        """Single (frame-stacked) observations with their action, uniform over every row: what BC
        trains on. Unlike `sample`, the last H rows of each episode are included (BC needs no
        future), and only the F frames the BC loss reads are copied, not the whole window.

        Arrays: images[key] (B, F, H, W, C) uint8, state (B, F, D), action (B, 1, A), reward (B, 1)."""
        if self.size == 0:
            raise ValueError("replay: no observation to sample yet")
        rows = rng.integers(0, self.size, batch_size)
        stack = self.frame_stack_rows(rows)
        out = {f"image:{k}": np.asarray(v[stack]) for k, v in self.images.items()}
        out["state"] = np.asarray(self.state[stack])
        if self.env_state is not None:
            out["env_state"] = np.asarray(self.env_state[stack])
        out["action"] = np.asarray(self.action[rows, None])
        out["reward"] = np.asarray(self.reward[rows, None])
        self._release_frame_pages()
        return out

    def _release_frame_pages(self) -> None:
        """Unmap the frame pages a sample touched: they stay in the OS page cache (cheap to read
        again) but leave this process's RSS, which therefore does not grow with the replay."""
        for arr in self.images.values():
            handle = getattr(arr, "_mmap", None)
            if handle is not None and hasattr(handle, "madvise"):
                handle.madvise(mmap.MADV_DONTNEED)

    def window(self, starts: np.ndarray) -> dict[str, np.ndarray]:
        """The rows of the windows starting at `starts`; frames before an episode start repeat it."""
        h, f = self.horizon, self.frame_stack
        obs_rows = starts[:, None] + np.arange(-(f - 1), h + 1)[None]
        obs_rows = np.maximum(obs_rows, self.episode_start[starts][:, None])
        act_rows = starts[:, None] + np.arange(h)[None]
        out = {f"image:{k}": np.asarray(v[obs_rows]) for k, v in self.images.items()}
        out["state"] = np.asarray(self.state[obs_rows])
        if self.env_state is not None:
            out["env_state"] = np.asarray(self.env_state[obs_rows])
        out["action"] = np.asarray(self.action[act_rows])
        out["reward"] = np.asarray(self.reward[act_rows])
        out["success"] = np.asarray(self.success[starts])
        out["return"] = self.return_to_go[act_rows]
        out["obs_rows"] = obs_rows
        if self.bc_features is not None:
            out["bc_features"] = np.asarray(self.bc_features[starts[:, None] + np.arange(h + 1)[None]])
        return out

    def frame_stack_rows(self, rows: np.ndarray) -> np.ndarray:
        """The frame-stack rows of observation rows `rows` (clamped to their episode start)."""
        stack = rows[:, None] + np.arange(-(self.frame_stack - 1), 1)[None]
        return np.maximum(stack, self.episode_start[rows][:, None])

    def update_priorities(self, starts: np.ndarray, priorities: np.ndarray) -> None:
        priorities = np.asarray(priorities, dtype=np.float64).reshape(-1)
        if not np.all(np.isfinite(priorities)):
            raise ValueError("priorities: expected finite values")
        priorities = np.maximum(priorities, 1e-6)  # a sampled window never becomes unsampleable
        self.priority[starts] = priorities

    # ------------------------------------------------------------------ checkpoints
    def flush(self) -> None:
        arrays = (
            *self.images.values(),
            self.state,
            self.env_state,
            self.action,
            self.reward,
            self.success,
            self.bc_features,
        )
        for arr in arrays:
            if isinstance(arr, np.memmap):
                arr.flush()

    def state_dict(self) -> dict[str, np.ndarray]:
        self.flush()
        return {
            "size": np.array(self.size),
            "num_episodes": np.array(self.num_episodes),
            "episode_start": self.episode_start[: self.size].copy(),
            "priority": self.priority[: self.size].copy(),
        }

    def load_state_dict(self, state: dict[str, np.ndarray]) -> None:
        """Restore the length and priorities saved at a checkpoint (rows after it are dropped)."""
        size = int(state["size"])
        if size > self.capacity:
            raise ValueError(f"replay state: {size} steps do not fit capacity {self.capacity}")
        self.size, self.num_episodes = size, int(state["num_episodes"])
        self.episode_start[:size] = state["episode_start"]
        self.priority[:] = 0.0
        self.priority[:size] = state["priority"]
        self.return_to_go[:] = 0.0
        starts = np.flatnonzero(np.diff(self.episode_start[:size], prepend=-1))
        for first, end in zip(starts, [*starts[1:], size], strict=True):
            self.return_to_go[first:end] = discounted_returns(self.reward[first:end], self.discount)


def discounted_returns(rewards: np.ndarray, discount: float) -> np.ndarray:
    """G_t = r_t + discount * G_{t+1}, G past the last row 0: (T,) -> (T,) float32."""
    out = np.empty(len(rewards), dtype=np.float64)
    acc = 0.0
    for t in range(len(rewards) - 1, -1, -1):
        acc = float(rewards[t]) + discount * acc
        out[t] = acc
    return out.astype(np.float32)
