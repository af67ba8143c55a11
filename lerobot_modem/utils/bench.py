"""Timing helpers shared by the benchmarks in scripts/ (they print ratios measured in one run)."""

from __future__ import annotations

import contextlib
import json
import statistics
import subprocess
import tempfile
import time
from collections.abc import Callable, Iterator
from pathlib import Path

import torch

# Tiny network sizes for the benchmarks' --smoke runs (they check the scripts, not the numbers).
SMOKE_SIZES: dict[str, int] = dict(mlp_dim=32, latent_dim=16, num_samples=20, num_elites=4)


def median_ms(fn: Callable[[], object], repeats: int, warmup: int = 2, best: bool = False) -> float:
    """Median (or, with `best`, minimum) wall time of `fn` in ms after `warmup` untimed calls.

    The minimum is the least disturbed run: use it when other processes share the cores (as
    timeit does); both sides of a ratio must use the same statistic."""
    for _ in range(warmup):
        fn()
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        fn()
        times.append(time.perf_counter() - start)
    return (min(times) if best else statistics.median(times)) * 1e3


def interleaved_best_ms(
    fns: dict[str, tuple[Callable[[], object], int]], rounds: int, warmup: int = 2
) -> dict[str, float]:
    """Best wall time in ms of each named `fn`, measured in `rounds` rounds that each call every
    fn its given number of times: the two sides of a ratio see the same machine state, so a
    slow phase of a shared machine (or a turbo one) cannot favour whichever was timed first."""
    for fn, _ in fns.values():
        for _ in range(warmup):
            fn()
    best = {name: float("inf") for name in fns}
    for _ in range(rounds):
        for name, (fn, calls) in fns.items():
            for _ in range(calls):
                start = time.perf_counter()
                fn()
                best[name] = min(best[name], time.perf_counter() - start)
    return {name: t * 1e3 for name, t in best.items()}


def matmul_gflops(
    dtype: torch.dtype, repeats: int = 10, shapes=((4096, 1024, 1024), (2048, 512, 512))
) -> float:
    """This machine's measured matmul throughput in `dtype` (best over a large and a
    planner-sized shape), in GFLOP/s."""
    best = 0.0
    for m, k, n in shapes:
        a, b = torch.randn(m, k).to(dtype), torch.randn(k, n).to(dtype)
        ms = median_ms(lambda a=a, b=b: a @ b, repeats, best=True)
        best = max(best, 2 * m * k * n / (ms * 1e-3) / 1e9)
    return best


def world_model_policy(
    input_features: dict,
    output_features: dict,
    method: str = "modem_v2",
    smoke: bool = False,
    dataset_stats: dict[str, dict[str, torch.Tensor]] | None = None,
):
    """A MoDem-V2 policy as the online phase trains it (paper defaults, CPU): world-model
    objective, learned encoder and actors initialised from the BC ones, train mode."""
    from lerobot_modem.policy import ModemV2Config, ModemV2Policy

    cfg = ModemV2Config(
        method=method,
        input_features=input_features,
        output_features=output_features,
        device="cpu",
        push_to_hub=False,
        training_objective="world_model",
        **(SMOKE_SIZES if smoke else {}),
    )
    torch.manual_seed(0)
    policy = ModemV2Policy(cfg, dataset_stats=dataset_stats)
    policy.initialize_learned_from_bc()
    policy.set_phase("online")
    policy.train()
    return policy


def update_step(
    policy, data: dict[str, torch.Tensor], per_weights=None, warmup: bool = True
) -> Callable[[], object]:
    """The training update as a function, called once here unless `warmup` is False.

    For our policies it is the online engine's own update: one `Learner.update` (forward,
    backward, each optimiser's grad-norm clip and Adam step, EMA `update()`), returning its
    `UpdateResult`. Any other LeRobot policy (the TD-MPC baseline) gets `lerobot-train`'s
    update: its config's optimiser preset (lr, grad-norm clip), forward, backward, step and the
    policy's own `update()` where it has one."""
    from lerobot_modem.online.learner import Learner
    from lerobot_modem.policy import ModemV2Policy

    if isinstance(policy, ModemV2Policy):
        learner = Learner(policy, phase="online")

        def step():
            return learner.update(dict(data), per_weights)
    else:
        preset = policy.config.get_optimizer_preset()
        params = [p for p in policy.parameters() if p.requires_grad]
        optimizer = preset.build(params)

        def step():
            loss, _ = policy.forward(dict(data))
            optimizer.zero_grad(set_to_none=True)
            loss.backward()
            torch.nn.utils.clip_grad_norm_(params, preset.grad_clip_norm)
            optimizer.step()
            if hasattr(policy, "update"):
                policy.update()

    if warmup:
        step()
    return step


@contextlib.contextmanager
def commit_checkout(repo: Path, commit: str) -> Iterator[Path]:
    """A detached git worktree of `commit` of `repo` in a temporary folder, removed on exit:
    the baseline code a benchmark measures beside this checkout's in the same run."""
    with tempfile.TemporaryDirectory(prefix="modem_baseline_") as tmp:
        target = Path(tmp) / "code"
        subprocess.run(
            ["git", "-C", str(repo), "worktree", "add", "--detach", str(target), commit], check=True
        )
        try:
            yield target
        finally:
            subprocess.run(
                ["git", "-C", str(repo), "worktree", "remove", "--force", str(target)], check=False
            )


def worker_result(name: str, cmd: list[str], env: dict[str, str], cwd: str, code_root: Path) -> dict:
    """Run a benchmark's worker process (`cmd`, which prints `RESULT <json>` with the root of
    the code it imported as "code") and return that result; fail if the worker failed or ran
    other code than `code_root` (a baseline checkout must measure the baseline)."""
    proc = subprocess.run(cmd, env=env, capture_output=True, text=True, cwd=cwd)
    lines = [line for line in proc.stdout.splitlines() if line.startswith("RESULT ")]
    if proc.returncode != 0 or not lines:
        raise RuntimeError(f"{name} worker ({code_root}) failed:\n{proc.stderr[-3000:]}")
    result = json.loads(lines[-1].removeprefix("RESULT "))
    if Path(result["code"]) != code_root.resolve():
        raise RuntimeError(f"{name}: measured the code at {result['code']}, not {code_root}")
    return result


def print_keys(values: dict[str, float | int | str]) -> None:
    """The machine-readable tail of every benchmark: one `key=value` per line."""
    for key, value in values.items():
        print(f"{key}={value:.4g}" if isinstance(value, float) else f"{key}={value}")
