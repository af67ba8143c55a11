"""Ready-made feature sets and size presets for benchmarks, the quickstart and tests."""

from __future__ import annotations

from lerobot.configs.types import FeatureType, PolicyFeature

# A preset that meets the 80 ms control period with margin on 2 CPU cores in float32:
# three learned pairs (six terminal estimates, each critic scoring the two other actors),
# half the population. Same algorithm, same code path as the paper's configuration.
CPU_REALTIME: dict[str, object] = dict(ensemble_size=4, num_samples=255, num_elites=32)

# Learning settings for runs of a few thousand env steps (the CPU comparison scales and the
# quickstart), where the paper's defaults hand the control to an ensemble fitted on too little
# data. Each was measured (README "The learning path"):
# * bc_noise_std 0.03: the BC policy's exploration (seeding, the BC branch's samples). At the
#   official 0.1 the planar push's seeding episodes never succeed (0.00 vs 0.46 deterministic,
#   50 episodes) and the incline push's raise ~14 safety violations each; at 0.03 0.26.
# * model_branch_min_ess 0.9: the model branch's trust region; after 3000 env steps (planar push,
#   state) the model branch alone scored 0.06 with the paper's top-k and 0.56 with it.
# * actor_pull_target bc_actor, actor_bc_floor 0.5: the learned actors stay anchored to the BC
#   actor (not to the replay's actions, more and more the planner's own as alpha grows) at no
#   less than half the weight after the transfer. Incline push (state, alpha 1 at 3000 steps):
#   0.00 success / 821 eval violations with the replay pull fading to 0, 1.00 / 0 with it; the
#   learned critics' values of their own actors had inflated to 3x the BC critic's while the
#   actors went to the action bounds.
# * exploration planned_mean, exploration_std 0.03: the model branch explores as the BC policy
#   does, its deterministic action plus noise of the BC policy's std. With the official sampled
#   elite plus noise of the elites' std (>= 0.1) the planar push's training episodes fail as
#   soon as the model branch acts in them: (state, fixed-planner runs, seeds 2 and 3) 0 of 16,
#   4 of 31 and 0 of 5 episodes with more than 30% model-branch steps succeeded, against about
#   half of the BC branch's, so the data of the transfer carried little reward; with this, 0.43 /
#   0.49 of all online episodes succeeded (tuning seeds 1 / 5; 0.11 / 0.18 exploring as before
#   with the ensemble_rank objective below, 0.31 / 0.48 with both changes).
# * actor_objective ensemble_rank: each learned actor maximises the planner's mean - 10 std over
#   every learned critic rather than its own critic alone. The model branch alone (30 held-out
#   episodes, tuning seed 1) 0.50 / 0.63 at 2000 / 4000 steps against 0.27 / 0.40 with the own
#   critic (BC actor 0.60); seed 5 dipped either way (0.00 / 0.03 at 2000, BC 0.93).
# * model_branch_first_action bc_actor: the model branch draws the first action of every
#   trajectory (the one executed) around the BC actor's, the later ones from the learned
#   actors. Learned actors anchored to within 0.02 of pi_0 still lost up to half its success
#   alone on the planar push; with this the model branch alone is at the BC actor's level
#   (3000-step checkpoints, 30 held-out episodes: 0.70 / 0.93 / 0.73 against 0.57 / 0.97 / 0.87)
#   and the planar runs end at 0.77 / 0.80 / 0.73 against BC's 0.70 / 0.80 / 0.60 (report
#   seeds; tuning seeds 0.70 / 0.90 against 0.77 / 0.90).
SMALL_DATA: dict[str, object] = dict(
    bc_noise_std=0.03, model_branch_min_ess=0.9, actor_pull_target="bc_actor", actor_bc_floor=0.5,
    exploration="planned_mean", exploration_std=0.03, actor_objective="ensemble_rank",
    model_branch_first_action="bc_actor",
)  # fmt: skip

# SMALL_DATA before its exploration, actor objective and model branch's first action changed:
# the scales whose README results were measured with it (64 px, the incline push's cost scale;
# MoDem on the incline push) keep it, so their commands reproduce them.
SMALL_DATA_BEFORE: dict[str, object] = SMALL_DATA | dict(
    exploration="sampled_elite", exploration_std=0.1, actor_objective="own_critic",
    model_branch_first_action="learned_actors",
)  # fmt: skip

# SMALL_DATA where the task is contact-bound (the incline push: a fingertip pressed on the bin
# floor near the goal is a violation): the BC policy's exploration and the model branch's at
# std 0.01 instead of 0.03. Tuning seeds 1 / 5 (state, 3000 steps): 210 / 70 training
# violations against 260 / 113 at 0.03 and MoDem's 543 / 320, success 0.55 / 0.90 (BC's) at
# both stds. Most of seed 1's are its BC policy's own: 62 violating steps in 20 deterministic
# evaluation episodes.
SMALL_DATA_CONTACT: dict[str, object] = SMALL_DATA | dict(bc_noise_std=0.01, exploration_std=0.01)

# SMALL_DATA with critics that see the reward at the first steps of an episode, and a BC branch
# that follows Q_0 once it has online data to go on:
# * value_floor 'return': every TD target at least the discounted return the episode collected
#   from that step. With one-step TD alone Q_0 still read ~0 up to step 20 of the planar push's
#   successful 50-step episodes after 4000 env steps (return 1.4 at step 0, 3.9 at step 20), so
#   no branch could rank the actions that decide the push; with the floor 1.28 against 1.40 at
#   step 0 (tuning seed 1, 4000 steps, scripts/eval_values.py).
# * bc_branch_temperature 1e4, bc_branch_min_ess 0.5, bc_branch_trust_ramp: the BC branch's
#   weights as sharp as a trust region of effective sample size 1 -> 0.5 allows, the region
#   widening with the agency schedule. On the floored run's checkpoints (tuning seed 1, 100
#   held-out episodes, BC actor 0.68) the sharp branch scored 0.59 / 0.52 / 0.84 / 0.93 after
#   1000 / 2000 / 3000 / 4000 env steps (seed 5: 0.75 with 66 violations after 1000, 0.93 at
#   4000, BC actor 0.94): harmful sharp from the start, hence the ramp. Without the floor the
#   same sharp branch scored 0.76 / 0.87 at 4000 (seeds 1 / 5).
# Measured (cpu_state_bf16_value_floor_ramp, README Results): tuning seeds 1 / 5 0.67 / 0.90 ->
# 0.97 / 1.00; report seeds 2 / 3 / 4 0.53 / 0.87 / 0.63 -> 0.67 / 0.90 / 0.63, the BC branch alone
# +8 / +3 / +23 over the BC actor on 100 held-out episodes, the agent as trained less where the
# gate handed alpha to the model branch. With the gate comparing the two branches
# (agency_gate_rule='branches', scale cpu_state_bf16_returns_branch_gate) alpha stays at 0 from
# 3000 steps on and the runs end at their BC branch: 0.90 / 0.97 / 0.53 at 8000 steps (with the
# BC branch's lower confidence bound, SMALL_DATA_RETURNS_LCB below, 0.87 / 0.97 / 0.93).
SMALL_DATA_RETURNS: dict[str, object] = SMALL_DATA | dict(
    value_floor="return", bc_branch_temperature=1e4, bc_branch_min_ess=0.5, bc_branch_trust_ramp=True,
)  # fmt: skip

# SMALL_DATA_RETURNS with a BC branch that ranks pi_0's samples by a lower confidence bound of
# Q_0's two heads, mean - 3 std, instead of their min (= mean - 0.71 std). Measured: with the
# branch gate the sharp branch (ESS 0.5 from 4000 steps on) pushed report seed 4's block on
# through the goal (22 of 100 held-out episodes solved and then lost after 8000 env steps, pi_0
# none; on the steps that start solved Q_0's scores of pi_0's samples spread nearly as much as
# before, std 0.09 against 0.10, and the chosen action moved as far from pi_0, 0.026:
# scripts/eval_failures.py --mode as_trained); on that checkpoint mean - 3 std
# scored 0.77 (official criterion 0.88) against 0.70 (0.92), mean - 10 std 0.73 (0.75), a
# trust region at ESS 0.7 instead 0.84 (0.86). On the tuning seeds' checkpoints mean - 3 std
# was within noise of the min (100 held-out episodes; seeds 1 / 5 after 4000 steps 0.92 / 0.96
# against 0.95 / 0.96, after 8000 0.96 / 0.99 against 0.96 / 1.00), ESS 0.7 cost seed 1 six
# points at 4000 (0.89). docs/results/learning_path_checks.csv. Trained with it (scale
# cpu_state_bf16_returns_branch_gate_lcb, 8000 steps): report seeds 2 / 3 / 4 BC 0.53 / 0.87 /
# 0.63 -> 0.87 / 0.97 / 0.93 (held out 0.89 / 0.85 / 0.99 against pi_0's 0.60 / 0.77 / 0.66; seed
# 4's lost pushes 22 -> 0), a fresh seed 6 0.90 -> 1.00; README Results.
SMALL_DATA_RETURNS_LCB: dict[str, object] = SMALL_DATA_RETURNS | dict(bc_branch_value_std_weight=-3.0)


def visual_features(
    cameras: tuple[str, ...] = ("left", "right"),
    image_size: int = 224,
    depth: bool = True,
    state_dim: int = 23,
    action_dim: int = 6,
) -> tuple[dict[str, PolicyFeature], dict[str, PolicyFeature]]:
    """Policy input/output features of a camera task (defaults: the paper's bin pick, 2 RGB-D
    cameras at 224 px, 23-D proprioception, 6-D action)."""
    inputs: dict[str, PolicyFeature] = {}
    for cam in cameras:
        inputs[f"observation.images.{cam}"] = PolicyFeature(FeatureType.VISUAL, (3, image_size, image_size))
        if depth:
            inputs[f"observation.images.{cam}_depth"] = PolicyFeature(
                FeatureType.VISUAL, (1, image_size, image_size)
            )
    inputs["observation.state"] = PolicyFeature(FeatureType.STATE, (state_dim,))
    return inputs, {"action": PolicyFeature(FeatureType.ACTION, (action_dim,))}
