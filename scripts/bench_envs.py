"""Env steps per second with rendering, per task and image size, and where the time goes.

Each task runs with its default cameras (bin pick has two) in `pixels` mode, driven by its scripted
expert so that contacts are realistic. The split comes from the env's own timers: physics (40
substeps incl. the safety monitor), render (all cameras), IK, and the rest (action pipeline,
observation assembly, Python), all wall-clock ms per step; "cpu ms" is the process CPU time per step
(all threads), which other jobs on the machine disturb less. One process; llvmpipe uses every core
unless LP_NUM_THREADS is set.
Ends with `steps_per_s_<task>_<px>=...` lines. Target: >= 150 steps/s at 96 px with one camera; the
two-camera tasks are also timed with their first camera alone (`steps_per_s_<task>_96_1cam`).

    python scripts/bench_envs.py                 # 300 steps per (task, size)
    python scripts/bench_envs.py --steps 20      # quick look
"""

from __future__ import annotations

import argparse
import os
import sys
import time

os.environ.setdefault("MUJOCO_GL", "egl")
os.environ.setdefault("HF_HUB_OFFLINE", "1")

import gymnasium as gym  # noqa: E402

from lerobot_modem.envs.experts import EXPERTS, make_expert  # noqa: E402
from lerobot_modem.envs.registration import gym_id, register_envs  # noqa: E402
from lerobot_modem.tasks import task as task_spec  # noqa: E402

SIZES = (64, 96, 224)


def bench(task: str, size: int, steps: int, cameras: tuple[str, ...] | None = None) -> dict[str, float]:
    kwargs = {} if cameras is None else {"cameras": cameras}
    env = gym.make(gym_id(task), image_size=size, disable_env_checker=True, **kwargs)
    base = env.unwrapped
    expert = make_expert(task)
    expert.reset(0)
    env.reset(seed=0)
    env.step(expert.act(env))  # warm-up: creates the renderer
    base.enable_timing()
    done, episode = 0, 0
    start, cpu_start = time.perf_counter(), time.process_time()
    while done < steps:
        _, _, terminated, truncated, _ = env.step(expert.act(env))
        done += 1
        if terminated or truncated:
            episode += 1
            expert.reset(episode)
            env.reset(seed=episode)  # resets are timed too: they are part of collecting data
    elapsed = time.perf_counter() - start
    cpu = time.process_time() - cpu_start
    timings = dict(base.timings)
    env.close()
    ms = {k: 1e3 * v / done for k, v in timings.items()}
    total_ms = 1e3 * elapsed / done
    ms["other"] = max(total_ms - sum(ms.values()), 0.0)
    return {
        "steps_per_s": done / elapsed,
        "cameras": len(base.cameras),
        "total_ms": total_ms,
        "cpu_ms": 1e3 * cpu / done,
        **ms,
    }


def main(argv: list[str] | None = None) -> dict[tuple[str, int], dict]:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=300, help="timed env steps per (task, size)")
    parser.add_argument("--tasks", nargs="+", default=list(EXPERTS), choices=list(EXPERTS))
    parser.add_argument("--sizes", nargs="+", type=int, default=list(SIZES))
    parser.add_argument(
        "--one-camera-px",
        type=int,
        default=96,
        help="size of the one-camera runs of two-camera tasks (0: none)",
    )
    args = parser.parse_args(argv)
    if args.steps < 1:
        parser.error("--steps must be >= 1")
    register_envs()
    results = {(task, px): bench(task, px, args.steps) for task in args.tasks for px in args.sizes}
    # The target is for one camera: the two-camera tasks also run with their first camera alone.
    for task in args.tasks:
        cams = task_spec(task).cameras
        if len(cams) > 1 and args.one_camera_px:
            results[task, f"{args.one_camera_px}_1cam"] = bench(
                task, args.one_camera_px, args.steps, cams[:1]
            )
    print(f"\nEnv steps/s with rendering ({args.steps} steps each); ms per step split by cost")
    print(
        f"{'task':<18} {'px':>4} {'cams':>4} {'steps/s':>8} {'physics':>8} {'render':>8} {'ik':>6} {'other':>6}"
        f" {'cpu ms':>7}"
    )
    for (task, px), r in results.items():
        print(
            f"{task:<18} {str(px).removesuffix('_1cam'):>4} {r['cameras']:>4} {r['steps_per_s']:>8.0f} {r['physics']:>8.2f}"
            f" {r['render']:>8.2f} {r['ik']:>6.2f} {r['other']:>6.2f} {r['cpu_ms']:>7.2f}"
        )
    print()
    for (task, px), r in results.items():
        print(f"steps_per_s_{task}_{px}={r['steps_per_s']:.1f}")
    sys.stdout.flush()
    return results


if __name__ == "__main__":
    main()
