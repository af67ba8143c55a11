"""How a checkpoint's policy fails on an object-to-goal task, and where the demos started.

Deterministic, seeded episodes (the engine's acting) in one mode of `eval_branches.py`
(`bc_actor` by default), each sorted into one outcome by the env's own success flag:

* `solved`: solved at the last step (the success criterion);
* `lost`: solved earlier, not at the end (the object pushed or rolled off the goal);
* `never`: never solved.

Per outcome: the closest and the final object-goal distance and how far the object moved from
its start. Then success per bin of the object's start along one axis (`--axis`, `--bins`), beside
how many demonstrations started in each bin (`--demos`, the LeRobot dataset the BC policy was
trained on, read offline; the demos must carry `observation.environment_state`, which the
state-mode runs record). A BC policy from ten demos fails mostly where none started, and an
agent whose planner stays close to it (MoDem-V2's trust regions) inherits those failures: they
are a missed object, not a small error of the action.

    python scripts/eval_failures.py <run>/checkpoints/last/pretrained_model \\
        --env.type modem_planar_push --obs state --episodes 100 --seed 71000 --demos <run>/demos

Keys: episodes_<outcome>, success, distance_min_<outcome>, moved_<outcome>, bin_<i>_low,
bin_<i>_high, success_bin_<i>, episodes_bin_<i> and, with --demos, demos_bin_<i>.
"""

from __future__ import annotations

import os

os.environ.setdefault("MUJOCO_GL", "egl")

OUTCOMES = ("solved", "lost", "never")
AXES = {"x": 0, "y": 1, "z": 2}


def outcome(solved_per_step: list[bool]) -> str:
    """The episode's outcome from the env's success flag at each step."""
    if solved_per_step[-1]:
        return "solved"
    return "lost" if any(solved_per_step) else "never"


def bin_edges(values, bins: int):
    """`bins` equal-width bins over the values' range (a single value: one bin around it)."""
    import numpy as np

    low, high = float(np.min(values)), float(np.max(values))
    if high - low < 1e-9:
        low, high = low - 1e-3, high + 1e-3
    return np.linspace(low, high, bins + 1)


def bin_counts(values, edges):
    """How many values fall in each bin (the last bin includes its upper edge)."""
    import numpy as np

    index = np.clip(np.searchsorted(edges, values, side="right") - 1, 0, len(edges) - 2)
    return np.bincount(index, minlength=len(edges) - 1), index


def demo_starts(root: str, axis: int):
    """The object's start along `axis` in every episode of the dataset at `root`."""
    from lerobot_modem.online.demos import open_episode_dataset, read_episodes

    ds = open_episode_dataset("local/demos", root, [])
    episodes = read_episodes(ds, [], ds.meta.total_episodes)
    if any(e.env_state is None for e in episodes):
        raise SystemExit(
            f"--demos: {root} has no 'observation.environment_state' (the object's pose); record the "
            "demos with --env.obs_type=state, or leave out --demos"
        )
    return [float(e.env_state[0, axis]) for e in episodes]


def main() -> None:
    from checkpoint_cli import (
        MODES,
        act_in_mode,
        checkpoint_parser,
        open_checkpoint,
    )  # scripts/, beside this file

    parser = checkpoint_parser(__doc__, env_type="modem_planar_push", obs="state", episodes=100, seed=71_000)
    parser.add_argument("--mode", default="bc_actor", choices=MODES)
    parser.add_argument("--axis", default="x", choices=tuple(AXES))
    parser.add_argument("--bins", type=int, default=4)
    parser.add_argument("--demos", default=None, help="the demos' LeRobot dataset folder (its root)")
    args = parser.parse_args()
    if args.bins < 1:
        parser.error(f"--bins: expected an int >= 1, got {args.bins}")
    if args.episodes < 1:
        parser.error(f"--episodes: expected an int >= 1, got {args.episodes}")

    import numpy as np

    from lerobot_modem.online.engine import act
    from lerobot_modem.utils.bench import print_keys

    env, policy, pre, post = open_checkpoint(args)
    task = env.unwrapped
    if not all(hasattr(task, name) for name in ("object_position", "goal_position")):
        raise SystemExit(
            f"--env.type {args.env_type}: the env has no object_position / goal_position; this "
            "diagnostic is for the object-to-goal tasks (planar push, incline push, bin pick)"
        )
    act_in_mode(policy, args.mode)
    policy.eval()

    axis = AXES[args.axis]
    rows = []
    for i in range(args.episodes):
        obs, info = env.reset(seed=args.seed + i)
        policy.reset()
        start = task.object_position
        done, solved, distance, moved = False, [], [], []
        while not done:
            obs, _, terminated, truncated, info = env.step(act(policy, obs, pre, post, explore=False))
            solved.append(bool(info["is_success"]))
            distance.append(float(np.linalg.norm(task.object_position - task.goal_position)))
            moved.append(float(np.linalg.norm(task.object_position - start)))
            done = terminated or truncated
        rows.append((outcome(solved), min(distance), distance[-1], max(moved), float(start[axis])))

    keys: dict[str, float | int] = {}
    print(f"{args.mode} on {args.episodes} episodes from seed {args.seed} ({args.env_type}, {args.obs})")
    print(f"{'outcome':<8}{'episodes':>10}{'closest (m)':>14}{'final (m)':>12}{'moved (m)':>12}")
    for name in OUTCOMES:
        sel = [r for r in rows if r[0] == name]
        keys[f"episodes_{name}"] = len(sel)
        if sel:
            closest, final, moved = (float(np.mean([r[k] for r in sel])) for k in (1, 2, 3))
            keys[f"distance_min_{name}"], keys[f"moved_{name}"] = closest, moved
            print(f"{name:<8}{len(sel):>10}{closest:>14.3f}{final:>12.3f}{moved:>12.3f}")
    keys["success"] = keys["episodes_solved"] / len(rows)

    starts = np.array([r[4] for r in rows])
    demos = None if args.demos is None else np.array(demo_starts(args.demos, axis))
    edges = bin_edges(starts if demos is None else np.concatenate((starts, demos)), args.bins)
    episodes_per_bin, index = bin_counts(starts, edges)
    solved_mask = np.array([r[0] == "solved" for r in rows])
    demos_per_bin = None if demos is None else bin_counts(demos, edges)[0]
    print(
        f"\nobject start along {args.axis} (m): success per bin"
        + ("" if demos is None else ", demos started there")
    )
    for b in range(args.bins):
        n, ok = int(episodes_per_bin[b]), int(solved_mask[index == b].sum())
        keys[f"bin_{b}_low"], keys[f"bin_{b}_high"] = float(edges[b]), float(edges[b + 1])
        keys[f"episodes_bin_{b}"] = n
        keys[f"success_bin_{b}"] = ok / n if n else float("nan")
        line = f"[{edges[b]:.3f}, {edges[b + 1]:.3f}]  {ok:>3}/{n:<3} solved"
        if demos_per_bin is not None:
            keys[f"demos_bin_{b}"] = int(demos_per_bin[b])
            line += f"   demos {int(demos_per_bin[b])}"
        print(line)
    print_keys(keys)


if __name__ == "__main__":
    main()
