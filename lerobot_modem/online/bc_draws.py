"""BC draws: several BC policies trained from the same demos under other seeds, and the choice of
pi_0 among them by the seeding episodes (`--bc_draws`).

Why: with ten demos, the BC policy a run starts from is largely its training's draw. On the CPU
planar push (state, 4000 BC steps) the same demos under other seeds for the initial weights and
the batches gave 0.28 to 0.91 success on 100 held-out episodes (docs/results/bc_data_checks.csv),
and MoDem-V2 keeps every action near pi_0's (its trust regions), so it inherits whichever draw it
got. The seeding episodes, which the paper runs with the exploring BC policy anyway, rank the draws
as their deterministic success does, so they can choose: each seeding episode acts with the draw
Thompson sampling picks from the successes so far (Beta(1 + successes, 1 + failures) per draw),
and when seeding ends the draw with the best posterior mean becomes pi_0: the BC encoder and
actor that the initial fit, the learned actors and the BC branch are built on.

Draw 0 is the run's own BC policy (what `--bc_draws=1`, the paper's single BC policy, trains);
draw i trains from seed `draw_seed(seed, i)`. Nothing else of the model differs between draws:
the dynamics, reward and critics are trained only after the choice.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import torch
from torch import Tensor

from lerobot_modem.policy.configuration_modem_v2 import ModemV2Config
from lerobot_modem.policy.world_model import WorldModel

# Seeds of the extra draws: far from the run seeds a comparison uses (1, 2, 3, ...).
BC_DRAW_SEED_STRIDE = 104_729
# The BC policy's parameters in WorldModel's state dict: the BC encoder (whole) and member 0 of
# the actor ensemble (the other members are the learned actors, copied from it after the choice).
_BC_ENCODER = "encoder_bc."
_ACTOR_LAYERS = ("pi1.", "pi2.", "pi3.")


def draw_seed(seed: int, index: int) -> int:
    """The training seed of draw `index` of a run with seed `seed` (draw 0: the run's own)."""
    return seed + BC_DRAW_SEED_STRIDE * index


def _bc_views(model: WorldModel) -> dict[str, Tensor]:
    """The BC policy's parameters as views into the model's own tensors (BC encoder, actor
    member 0): what `bc_state` copies out and `load_bc_state` copies into."""
    views = {}
    for name, value in model.state_dict().items():
        if name.startswith(_BC_ENCODER):
            views[name] = value
        elif name.startswith(_ACTOR_LAYERS):
            views[name] = value[:1]
    return views


def bc_state(model: WorldModel) -> dict[str, Tensor]:
    """A copy of the BC policy's parameters (BC encoder, actor member 0)."""
    return {name: view.detach().clone() for name, view in _bc_views(model).items()}


@torch.no_grad()
def load_bc_state(model: WorldModel, state: dict[str, Tensor]) -> None:
    """Make `state` (from `bc_state`) the model's BC policy, in place (the learned actors keep
    their weights; the planner's cached copy sees the change through the weights' versions)."""
    views = _bc_views(model)
    if set(state) != set(views):
        raise ValueError(
            f"BC draw: parameters {sorted(set(state) ^ set(views))} differ from the model's BC policy; "
            "the draws were saved for another configuration"
        )
    for name, value in state.items():
        target = views[name]
        if target.shape != value.shape:
            raise ValueError(
                f"BC draw: {name} has shape {tuple(value.shape)}, the model's {tuple(target.shape)}"
            )
        target.copy_(value)


def fresh_bc_state(cfg: ModemV2Config) -> dict[str, Tensor]:
    """A newly initialised BC policy from the global torch RNG (as the policy's own is)."""
    return bc_state(WorldModel(cfg))


def thompson_draw(successes: list[int], episodes: list[int], rng: np.random.Generator) -> int:
    """The draw the next seeding episode acts with: the largest sample of Beta(1 + s, 1 + n - s)."""
    s, n = np.asarray(successes, float), np.asarray(episodes, float)
    return int(np.argmax(rng.beta(1.0 + s, 1.0 + n - s)))


def best_draw(successes: list[int], episodes: list[int]) -> int:
    """The draw with the best posterior mean success (1 + s) / (2 + n); ties go to the lower
    index, so with no evidence the run keeps its own BC policy (draw 0)."""
    s, n = np.asarray(successes, float), np.asarray(episodes, float)
    return int(np.argmax((1.0 + s) / (2.0 + n)))


@dataclass
class BCDraws:
    """The draws of one run and what the seeding episodes made of them."""

    seeds: list[int]
    states: list[dict[str, Tensor]]
    """Each draw's BC parameters (`bc_state`); dropped once one is chosen."""
    episodes: list[int] = field(default_factory=list)
    successes: list[int] = field(default_factory=list)
    returns: list[float] = field(default_factory=list)
    """Sum of the task returns of each draw's seeding episodes."""
    acting: int = 0
    """The draw loaded as the BC policy (acting in the current seeding episode)."""
    chosen: int | None = None

    def __post_init__(self) -> None:
        count = len(self.seeds)
        if len(self.states) not in (0, count) or (self.chosen is None and len(self.states) != count):
            raise ValueError(f"BC draws: {len(self.states)} parameter sets for {count} draws")
        for name in ("episodes", "successes", "returns"):
            values = getattr(self, name)
            if not values:
                setattr(self, name, [0.0 if name == "returns" else 0] * count)
            elif len(values) != count:
                raise ValueError(f"BC draws: {name} has {len(values)} entries for {count} draws")

    def start_episode(self, model: WorldModel, rng: np.random.Generator) -> int:
        """Load the draw the next seeding episode acts with (Thompson sampling)."""
        if self.chosen is not None:
            raise RuntimeError("BC draws: pi_0 is already chosen; the seeding episodes are over")
        self.acting = thompson_draw(self.successes, self.episodes, rng)
        load_bc_state(model, self.states[self.acting])
        return self.acting

    def record(self, success: bool, task_return: float) -> None:
        """The outcome of a seeding episode the acting draw ran."""
        self.episodes[self.acting] += 1
        self.successes[self.acting] += int(success)
        self.returns[self.acting] += float(task_return)

    def choose(self, model: WorldModel) -> int:
        """End of seeding: load the draw with the best posterior mean as pi_0, for good."""
        self.chosen = self.acting = best_draw(self.successes, self.episodes)
        load_bc_state(model, self.states[self.chosen])
        self.states = []
        return self.chosen

    def summary(self) -> dict:
        """JSON-ready record (the run folder's bc_draws.json)."""
        return {
            "seeds": self.seeds,
            "episodes": self.episodes,
            "successes": self.successes,
            "returns": [round(r, 4) for r in self.returns],
            "chosen": self.chosen,
        }

    def state_dict(self) -> dict:
        return {**self.summary(), "returns": self.returns, "acting": self.acting, "states": self.states}

    @classmethod
    def from_state_dict(cls, state: dict) -> BCDraws:
        known = {"seeds", "states", "episodes", "successes", "returns", "acting", "chosen"}
        if not isinstance(state, dict) or set(state) != known:
            raise ValueError(
                "BC draws: training_state/bc_draws.pt is not a BC-draws checkpoint (written by another "
                "version?); continue in a new output_dir"
            )
        return cls(**state)
