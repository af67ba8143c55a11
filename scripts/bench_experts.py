"""Scripted-expert success over N seeded episodes per task (acceptance: >= 90% on 100 episodes).

Success is counted at the final step of the episode (stricter than lerobot-eval's "solved at any
step", which is also printed). Runs in `state` mode: the experts read privileged state and
rendering would not change the outcome. Ends with `expert_success_<task>=<0..1>` lines.

    python scripts/bench_experts.py                  # 100 episodes per task (~1-2 min on 2 cores)
    python scripts/bench_experts.py --episodes 5     # quick look
"""

from __future__ import annotations

import argparse
import os
import sys
import time

os.environ.setdefault("MUJOCO_GL", "egl")
os.environ.setdefault("HF_HUB_OFFLINE", "1")

import gymnasium as gym  # noqa: E402
import numpy as np  # noqa: E402

from lerobot_modem.envs.experts import EXPERTS, make_expert, run_expert_episode  # noqa: E402
from lerobot_modem.envs.registration import gym_id, register_envs  # noqa: E402


def bench_task(task: str, episodes: int, seed: int) -> dict[str, float]:
    env = gym.make(gym_id(task), obs_type="state", disable_env_checker=True)
    expert = make_expert(task)
    start = time.perf_counter()
    results = [run_expert_episode(env, expert, seed + i) for i in range(episodes)]
    elapsed = time.perf_counter() - start
    env.close()
    steps = sum(r["steps"] for r in results)
    return {
        "success": float(np.mean([r["success"] for r in results])),
        "ever_success": float(np.mean([r["ever_success"] for r in results])),
        "violations_per_episode": float(np.mean([r["violations"] for r in results])),
        "episodes_with_violations": float(np.mean([r["violations"] > 0 for r in results])),
        "steps_per_s": steps / elapsed,
        "failed_seeds": [seed + i for i, r in enumerate(results) if r["success"] < 1.0],
    }


def main(argv: list[str] | None = None) -> dict[str, dict]:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--episodes", type=int, default=100)
    parser.add_argument("--seed", type=int, default=0, help="first seed; episode i uses seed + i")
    parser.add_argument("--tasks", nargs="+", default=list(EXPERTS), choices=list(EXPERTS))
    args = parser.parse_args(argv)
    if args.episodes < 1:
        parser.error("--episodes must be >= 1")
    register_envs()
    table = {task: bench_task(task, args.episodes, args.seed) for task in args.tasks}
    print(f"\nScripted experts, {args.episodes} seeded episodes per task (seeds {args.seed}..)")
    print(
        f"{'task':<18} {'success':>8} {'ever':>6} {'viol/ep':>8} {'eps w/ viol':>12} {'steps/s':>8}  failed seeds"
    )
    for task, row in table.items():
        print(
            f"{task:<18} {row['success']:>8.2f} {row['ever_success']:>6.2f} {row['violations_per_episode']:>8.2f}"
            f" {row['episodes_with_violations']:>12.2f} {row['steps_per_s']:>8.0f}  {row['failed_seeds'][:10]}"
        )
    print()
    for task, row in table.items():
        print(f"expert_success_{task}={row['success']:.4f}")
    sys.stdout.flush()
    return table


if __name__ == "__main__":
    main()
