"""How a checkpoint's policy fails on an object-to-goal task, and where the demos started.

Deterministic, seeded episodes (the engine's acting) in one mode of `eval_branches.py`
(`bc_actor` by default), each sorted into one outcome by the env's own success flag:

* `solved`: solved at the last step (the success criterion);
* `lost`: solved earlier, not at the end (the object pushed or rolled off the goal);
* `never`: never solved.

Per outcome: the closest and the final object-goal distance and how far the object moved from
its start. For the `lost` episodes, how they were lost: the steps they were solved, and where
the object ended relative to the goal along the push line (start -> goal: + = pushed past the
goal) and across it, and how far the end effector was from the object after the step that took
it off the goal (a few cm: the gripper was still at the block, pushing it off; far: it had left
and the object drifted or was knocked later). With `--reward-model`, the learned reward model's
prediction for every executed action against the reward the step got: a planner cannot stop
for a loss of reward its model does not predict. Then success per bin of the object's start
along one axis (`--axis`, `--bins`), beside how many demonstrations started in each bin
(`--demos`, the LeRobot dataset the BC policy was trained on, read offline; the demos must carry
`observation.environment_state`, which the state-mode runs record). A BC policy from ten demos
fails mostly where none started, and an agent whose planner stays close to it (MoDem-V2's trust
regions) inherits those failures: they are a missed object, not a small error of the action.

Where the BC branch acts (the planning modes at alpha < 1), how it moves pi_0's action, on the
steps that start with the task solved and on the others: the spread (std) of Q_0's scores over
pi_0's samples and how far the chosen action is from the samples' mean (~pi_0) — a branch that
keeps moving the action once the task is solved as much as before pushes the object on.
`--set FIELD=VALUE` overrides a planner field first (as in `eval_branches.py`).

    python scripts/eval_failures.py <run>/checkpoints/last/pretrained_model \\
        --env.type modem_planar_push --obs state --episodes 100 --seed 71000 --demos <run>/demos

Keys: episodes_<outcome>, success, distance_min_<outcome>, moved_<outcome>, and for lost
episodes steps_solved_lost, past_goal_lost, across_goal_lost, ee_to_object_at_exit_lost; with
--reward-model the learned reward's mean prediction for the executed actions on rewarded and
unrewarded steps, on the steps that took a lost episode's object off the goal and on those that
brought an object onto it (reward_pred_rewarded, reward_pred_unrewarded, reward_pred_exit_lost,
reward_pred_entry); where the BC branch acted, bc_q0_spread_<on|off>_goal and
bc_shift_<on|off>_goal (steps that start solved / not); bin_<i>_low, bin_<i>_high,
success_bin_<i>, episodes_bin_<i> and, with --demos, demos_bin_<i>.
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


def goal_frame(start, goal, position) -> tuple[float, float]:
    """`position` relative to the goal in the table-plane frame of the push line (start -> goal):
    (along, across) in metres, along > 0 past the goal, across the unsigned lateral offset."""
    import numpy as np

    line = np.asarray(goal[:2], float) - np.asarray(start[:2], float)
    direction = line / max(float(np.linalg.norm(line)), 1e-9)
    rel = np.asarray(position[:2], float) - np.asarray(goal[:2], float)
    return float(rel @ direction), float(abs(rel[0] * direction[1] - rel[1] * direction[0]))


def exit_step(solved_per_step: list[bool]) -> int | None:
    """The first unsolved step after the last solved one (None: never solved, or solved at the end)."""
    last = max((t for t, s in enumerate(solved_per_step) if s), default=None)
    return None if last is None or last == len(solved_per_step) - 1 else last + 1


def predicted_reward(policy, batch, action) -> float:
    """The learned reward model's r(z, a) for the action just selected, z the learned encoder's
    latent of the observation it was selected from (the policy's current frame stack)."""
    import torch

    images = {cam: torch.cat(list(policy._frames[cam]), dim=1) for cam in policy.config.camera_names}
    z = policy.model.encode(images, policy._state(batch, None), "learned")
    return float(policy.model.next(z, action.to(z.dtype))[1][0])


def bc_branch_step(info, action) -> tuple[float, float] | None:
    """(std of Q_0's scores over pi_0's samples, distance of the chosen action from the samples'
    mean) of a step the BC branch chose (row 0), None where the BC actor or the model branch did."""
    if info is None or info.actor_only or bool(info.used_model[0]) or "bc" not in info.values:
        return None
    values, samples = info.values["bc"][0].float(), info.candidates[0].float()
    shift = (action[0].float() - samples.mean(0)).norm()
    return float(values.std()), float(shift)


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
    from checkpoint_cli import (  # scripts/, beside this file
        MODES,
        act_in_mode,
        add_set_option,
        apply_sets,
        checkpoint_parser,
        open_checkpoint,
    )

    parser = checkpoint_parser(__doc__, env_type="modem_planar_push", obs="state", episodes=100, seed=71_000)
    parser.add_argument("--mode", default="bc_actor", choices=MODES)
    parser.add_argument("--axis", default="x", choices=tuple(AXES))
    parser.add_argument("--bins", type=int, default=4)
    parser.add_argument("--demos", default=None, help="the demos' LeRobot dataset folder (its root)")
    parser.add_argument(
        "--reward-model", action="store_true",
        help="also the learned reward model's prediction for every executed action, against the reward it got",
    )  # fmt: skip
    add_set_option(parser)
    args = parser.parse_args()
    if args.bins < 1:
        parser.error(f"--bins: expected an int >= 1, got {args.bins}")
    if args.episodes < 1:
        parser.error(f"--episodes: expected an int >= 1, got {args.episodes}")

    import numpy as np
    import torch

    from lerobot_modem.online.engine import env_action, policy_observation
    from lerobot_modem.utils.bench import print_keys

    env, policy, pre, post = open_checkpoint(args)
    apply_sets(parser, policy.config, args.set)
    task = env.unwrapped
    if not all(hasattr(task, name) for name in ("object_position", "goal_position")):
        raise SystemExit(
            f"--env.type {args.env_type}: the env has no object_position / goal_position; this "
            "diagnostic is for the object-to-goal tasks (planar push, incline push, bin pick)"
        )
    act_in_mode(policy, args.mode)
    policy.eval()

    axis = AXES[args.axis]
    rows, lost, reward_rows = [], [], []
    # the BC branch's steps, by whether the task was solved before the step
    bc_steps: dict[str, list[tuple[float, float]]] = {"on_goal": [], "off_goal": []}
    for i in range(args.episodes):
        obs, info = env.reset(seed=args.seed + i)
        policy.reset()
        start = task.object_position
        done, solved, distance, moved, ee_gap, predicted = False, [], [], [], [], []
        while not done:
            with torch.no_grad():
                batch = policy_observation(obs, pre)
                a = policy.select_action(batch, explore=False)
                if args.reward_model:
                    predicted.append(predicted_reward(policy, batch, a))
                action = env_action(a, post)
                step_stats = bc_branch_step(policy.last_plan_info, a)
            if step_stats is not None:
                bc_steps["on_goal" if solved and solved[-1] else "off_goal"].append(step_stats)
            obs, _, terminated, truncated, info = env.step(action)
            solved.append(bool(info["is_success"]))
            distance.append(float(np.linalg.norm(task.object_position - task.goal_position)))
            moved.append(float(np.linalg.norm(task.object_position - start)))
            ee_gap.append(float(np.linalg.norm(task.ee_position[:2] - task.object_position[:2])))
            done = terminated or truncated
        rows.append((outcome(solved), min(distance), distance[-1], max(moved), float(start[axis])))
        exit = exit_step(solved)
        for t, r_hat in enumerate(predicted):  # the reward of step t is the task solved after it
            entry = solved[t] and (t == 0 or not solved[t - 1])
            reward_rows.append((r_hat, solved[t], t == exit, entry))
        if exit is not None:
            where = goal_frame(start, task.goal_position, task.object_position)
            lost.append((sum(solved), *where, ee_gap[exit]))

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
    if lost:
        names = ("steps_solved_lost", "past_goal_lost", "across_goal_lost", "ee_to_object_at_exit_lost")
        for k, name in enumerate(names):
            keys[name] = float(np.mean([r[k] for r in lost]))
        print(
            f"lost: solved {keys['steps_solved_lost']:.1f} steps on average, ended "
            f"{keys['past_goal_lost']:+.3f} m along the push line (+ = past the goal) and "
            f"{keys['across_goal_lost']:.3f} m across it; the end effector "
            f"{keys['ee_to_object_at_exit_lost']:.3f} m from the object when it left the goal"
        )

    if reward_rows:
        r_hat = np.array([r[0] for r in reward_rows])
        rewarded = np.array([r[1] for r in reward_rows])
        exits, entries = np.array([r[2] for r in reward_rows]), np.array([r[3] for r in reward_rows])
        masks = (("rewarded", rewarded), ("unrewarded", ~rewarded), ("exit_lost", exits), ("entry", entries))
        for name, mask in masks:
            if mask.any():
                keys[f"reward_pred_{name}"] = float(r_hat[mask].mean())
        print(
            "learned reward of the executed actions: "
            + ", ".join(f"{k[12:]} {v:.2f}" for k, v in keys.items() if k.startswith("reward_pred_"))
            + " (the task's reward: 1 on rewarded steps, 0 elsewhere; exit_lost: the step that took a"
            " lost episode's object off the goal, reward 0; entry: a step that brought it onto the goal, reward 1)"
        )

    parts = []
    for where, steps in bc_steps.items():
        if steps:
            keys[f"bc_q0_spread_{where}"] = float(np.mean([st[0] for st in steps]))
            keys[f"bc_shift_{where}"] = float(np.mean([st[1] for st in steps]))
            parts.append(
                f"{len(steps)} steps, Q_0 spread over pi_0's samples {keys[f'bc_q0_spread_{where}']:.4f}, "
                f"chosen action {keys[f'bc_shift_{where}']:.4f} from their mean"
            )
    if parts:
        print("BC branch, steps that start solved / not: " + ", ".join(parts))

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
