"""How well `--bc_draws` chooses pi_0, and what more seeding episodes would buy: a simulation.

Reads the measured BC draws of `scripts/bc_data_check.py` (one CSV row per draw and episode set,
`docs/results/bc_data_checks.csv`): for each run seed, every draw's success exploring as the
seeding policy (the Bernoulli a seeding episode draws) and its deterministic success on held-out
episodes (what the chosen pi_0 is then worth). Each repetition plays `n` seeding episodes with
the engine's own rules (`thompson_draw` picks the acting draw, `best_draw` chooses at the end;
`--rule uniform` cycles through the draws instead) and scores the chosen draw's held-out success.

    python scripts/simulate_bc_choice.py --episodes 20,40,60,100

Keys per run seed s and n: `heldout_chosen_s<s>_n<n>` (mean over repetitions), `p_best_s<s>_n<n>`
(share of repetitions that chose the best held-out draw); per seed `heldout_own_s<s>` (draw 0)
and `heldout_best_s<s>`.
"""

from __future__ import annotations

import argparse
import csv
import sys
from pathlib import Path

import numpy as np

DEFAULT_CSV = Path(__file__).resolve().parents[1] / "docs" / "results" / "bc_data_checks.csv"


def measured_draws(rows: list[dict], scale: str, heldout_seeds: str) -> dict[int, dict[str, list[float]]]:
    """{run seed: {"explore": [...], "heldout": [...]}} per draw, in draw order (the engine's
    `draw_seed` numbering: draw i trained with seed `draw_seed(run seed, i)`)."""
    from lerobot_modem.online.bc_draws import draw_seed

    per_seed: dict[int, dict[int, dict[str, float]]] = {}
    for row in rows:
        if row["scale"] != scale:
            continue
        draw = per_seed.setdefault(int(row["seed"]), {}).setdefault(int(row["train_seed"]), {})
        if row["acting"].startswith("exploring"):
            draw["explore"] = float(row["success"])
        elif row["eval_seeds"] == heldout_seeds:
            draw["heldout"] = float(row["success"])
    out = {}
    for seed, draws in sorted(per_seed.items()):
        order = [draw_seed(seed, i) for i in range(len(draws))]
        if set(order) != set(draws):
            raise ValueError(
                f"run seed {seed}: the train_seed of {len(draws)} draws should be {order} "
                f"(draw_seed), got {sorted(draws)}"
            )
        missing = [s for s in order if set(draws[s]) != {"explore", "heldout"}]
        if missing:
            raise ValueError(
                f"run seed {seed}: every draw needs an exploring row and a deterministic row on eval "
                f"seeds {heldout_seeds}; incomplete: train_seed {missing}"
            )
        out[seed] = {k: [draws[s][k] for s in order] for k in ("explore", "heldout")}
    return out


def simulate(
    explore: list[float],
    heldout: list[float],
    episodes: int,
    repetitions: int,
    rule: str,
    rng: np.random.Generator,
) -> tuple[float, float]:
    """(mean held-out success of the chosen draw, share of repetitions choosing the best)."""
    from lerobot_modem.online.bc_draws import best_draw, thompson_draw

    p, h = np.asarray(explore), np.asarray(heldout)
    chosen = np.empty(repetitions, dtype=int)
    for r in range(repetitions):
        successes, tries = [0] * len(p), [0] * len(p)
        for t in range(episodes):
            i = thompson_draw(successes, tries, rng) if rule == "thompson" else t % len(p)
            successes[i] += int(rng.random() < p[i])
            tries[i] += 1
        chosen[r] = best_draw(successes, tries)
    return float(h[chosen].mean()), float(np.mean(h[chosen] == h.max()))


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--csv", type=Path, default=DEFAULT_CSV, help="bc_data_check.py rows")
    parser.add_argument("--scale", default="cpu_state_bc_draws", help="the scale whose draws were measured")
    parser.add_argument("--heldout-seeds", default="71000", help="eval_seeds of the held-out rows")
    parser.add_argument("--episodes", default="20,40,60,100", help="seeding episodes, comma-separated")
    parser.add_argument("--repetitions", type=int, default=2000)
    parser.add_argument("--rule", choices=("thompson", "uniform"), default="thompson")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args(argv)
    try:
        counts = [int(n) for n in args.episodes.split(",")]
    except ValueError:
        parser.error(f"--episodes: expected comma-separated integers, got {args.episodes!r}")
    if min(counts) < 1 or args.repetitions < 1:
        parser.error("--episodes and --repetitions: expected integers >= 1")
    if not args.csv.is_file():
        parser.error(f"--csv: {args.csv} is not a file")
    with args.csv.open() as f:
        rows = list(csv.DictReader(f))
    try:
        draws = measured_draws(rows, args.scale, args.heldout_seeds)
    except ValueError as err:
        sys.exit(f"--csv: {err}")
    if not draws:
        sys.exit(f"--csv: no rows of scale {args.scale!r} in {args.csv}")

    from lerobot_modem.utils.bench import print_keys

    rng = np.random.default_rng(args.seed)
    keys: dict[str, float] = {}
    print(
        f"{args.rule}, {args.repetitions} repetitions; held-out success of the chosen draw (share choosing the best)"
    )
    for seed, measured in draws.items():
        h = measured["heldout"]
        keys[f"heldout_own_s{seed}"], keys[f"heldout_best_s{seed}"] = h[0], max(h)
        cells = []
        for n in counts:
            mean, p_best = simulate(measured["explore"], h, n, args.repetitions, args.rule, rng)
            keys[f"heldout_chosen_s{seed}_n{n}"], keys[f"p_best_s{seed}_n{n}"] = mean, p_best
            cells.append(f"n={n}: {mean:.3f} ({p_best:.2f})")
        print(f"seed {seed}: own {h[0]:.2f}, best {max(h):.2f}; " + ", ".join(cells))
    print_keys(keys)


if __name__ == "__main__":
    main()
