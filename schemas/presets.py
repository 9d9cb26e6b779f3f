"""The factory presets (DESIGN §3): data, not code paths. Later stages add their sections."""

from __future__ import annotations

from typing import Literal, get_args

from pydantic import BaseModel, ConfigDict, Field, model_validator

from schemas.control import PPOSettings
from schemas.dataset import ReleaseConfig, RolloutConfig
from schemas.errors import ConfigError
from schemas.skills import SKILLS
from schemas.to_generation import BoxPickupGrid, ShelfPushGrid, ToGenerationConfig, WipeGrid
from schemas.vla import VARIANTS, VlaModelConfig, VlaTrainingConfig

PresetName = Literal["smoke", "local", "bench", "paper"]
"""A preset's name as flow parameters take it (a choice in the Prefect UI, validated before a run starts)."""
PRESET_NAMES: tuple[str, ...] = get_args(PresetName)


class Preset(BaseModel):
    """Everything a factory run needs, stage by stage."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    name: str
    seed: int = Field(0, description="seed recorded in every manifest")
    to_generation: dict[str, ToGenerationConfig]
    fct_training: PPOSettings = PPOSettings()
    fct_training_by_skill: dict[str, PPOSettings] = Field(default_factory=dict, description=(
        "a skill's own controller-training settings, replacing fct_training for that skill only"))
    rollouts: RolloutConfig = RolloutConfig()
    release: ReleaseConfig = ReleaseConfig()
    vla: VlaTrainingConfig = VlaTrainingConfig()

    @model_validator(mode="after")
    def _known_skills(self) -> Preset:
        unknown = sorted(set(self.fct_training_by_skill) - set(SKILLS))
        if unknown:
            raise ValueError(f"fct_training_by_skill names unknown skills {unknown} (allowed: {', '.join(SKILLS)})")
        return self

    def fct_settings(self, skill: str) -> PPOSettings:
        """The settings ``skill``'s controllers train with: its own entry, else the preset's ``fct_training``."""
        return self.fct_training_by_skill.get(skill, self.fct_training)


def _to(wipe: WipeGrid, shelf: ShelfPushGrid, pickup: BoxPickupGrid) -> dict[str, ToGenerationConfig]:
    return {
        "wipe": ToGenerationConfig(skill="wipe", grid=wipe),
        "shelf_push": ToGenerationConfig(skill="shelf_push", grid=shelf),
        "box_pickup": ToGenerationConfig(skill="box_pickup", grid=pickup),
    }


_LOCAL_FORCES = (2.5, 5.0, 7.5, 10.0, 12.5, 15.0, 17.5, 20.0)
_BENCH_FORCES = tuple(float(f) for f in range(1, 21))
_PAPER_FORCES = tuple(f / 2 for f in range(1, 41))
# CPU presets: DAgger from the privileged teacher. PPO fine-tuning stays available (``iterations``) but no preset
# uses it: no committed command shows it helping at these sample budgets (smoke runs two iterations to test it).
_FINE_TUNE_STD = 0.1
# The local preset records its release with the privileged teacher: `make factory` with the local FCT students as
# recorders released 2 of 12 wipe and 0 of 12 shelf episodes after 3 attempts each (their closed-loop force error in
# training was 6-8 N, the teacher's 0.7 N). The bench students complete their tasks (Table I: 94 / 90 / 93 %), so
# bench records with them, as the paper does: a planner trained on the states the deployed students produce scored
# 73.3 % (C6) in closed loop where it scored 56.7 % trained on the teacher's (results/README.md), at yield
# 0.98 / 1.00 / 1.00 (the teacher's 1.00 / 0.86 / 1.00); both with the previous students (release v4). The current
# students recorded v5 at yield 1.00 / 0.94 / 0.95 (shelf: 2 falls in 64 attempts).
_SHELF_POSITIONS = tuple((dx, dy) for dx in (-0.02, 0.0, 0.02) for dy in (-0.03, 0.0, 0.03)) + ((0.03, 0.03),)

# bench: DAgger alone (the best of 3 rounds by the evaluation protocol's success, then force error). With the
# earlier open-loop TO expert, 10 critic-only + 50 PPO iterations after DAgger raised wipe FCT's MAE from 2.8 to
# 13.1 N (one exploration run outside the repo's commands, bench library, seed 0): at this budget PPO traded force
# for the tracking rewards.
_BENCH_TRAINING = PPOSettings(num_envs=128, iterations=0, imitation_rounds=3)
# Shelf has 200 reference trajectories (20 forces x 10 box positions): 128 envs visit each 0.64 times per DAgger
# round, the local preset's 64 each of its 32 twice. At 256 the bench student's Table I success rose from 82 to
# 98 % and C7's closed-loop joint success from 40.0 to 46.7 % (shelf task 27 -> 90 %), while its force MAE grew from
# 6.6 to 10.0 N (results/README.md). It trained in 68 min beside other jobs (128 envs: 76 min): the
# rounds' 200-episode selection score, not the collection, dominates them.
_BENCH_SHELF_TRAINING = _BENCH_TRAINING.model_copy(update={"num_envs": 256})

# Bench episodes per skill: C7 trained on 30 (76 training episodes in all) reached its lowest validation flow loss
# at ~1 200 of its 3 000 steps and then overfit. On 60 the lowest is at 2 450 and its shelf palm targets are 4.9 cm
# from the reference's instead of 10.3, though its closed-loop joint success did not move (40.0 against 42.2 %;
# results/README.md). The plan is prefix-stable (`plan_episodes`), so the first 30 episodes' shards are the ones
# recorded before.
_BENCH_EPISODES = 60

# VLA steps (batch 32, two torch threads, cached features). local: C0 and C7 after the release's features in
# `make factory`; bench: all nine variants; paper: the paper's 40 000-step checkpoint.
_LOCAL_VLA_STEPS = 1000
_BENCH_VLA_STEPS = 3000
_COMPARED_SEEDS = {"C4": 3, "C6": 3, "C7": 3}
"""Three training seeds for the rows whose order the paper's comparison turns on (concatenation, token, token + aux),
one for the others."""

PRESETS: dict[str, Preset] = {
    "smoke": Preset(name="smoke", to_generation=_to(  # the shortest references (one double stroke, 2 s holds)
        WipeGrid(forces_n=(5.0, 15.0), duration_s=5.2),
        ShelfPushGrid(forces_n=(5.0, 15.0), duration_s=6.2),
        BoxPickupGrid(forces_n=(5.0, 15.0), masses_kg=(0.5,), duration_s=5.6),  # 1 kg needs 6.3 N (grip margin)
    ), fct_training=PPOSettings(num_envs=4, iterations=2, num_steps_per_env=8, hidden_dims=(32, 32),
                                num_learning_epochs=1, num_mini_batches=1, imitation_rounds=1, imitation_steps=20,
                                init_noise_std=_FINE_TUNE_STD),
        rollouts=RolloutConfig(episodes=2, episodes_per_shard=2, simulations_per_batch=2, recorder="teacher"),
        release=ReleaseConfig(name="g1-force-smoke"),
        vla=VlaTrainingConfig(steps=4, batch_size=4, eval_every=2, seeds={"C7": 2},  # a second seed: the path tested
                              model=VlaModelConfig(width=32, heads=2, dit_layers=2))),
    "local": Preset(name="local", to_generation=_to(
        WipeGrid(forces_n=_LOCAL_FORCES, table_heights_m=(0.66, 0.67, 0.68)),
        ShelfPushGrid(forces_n=_LOCAL_FORCES, box_offsets_m=((0.0, 0.0), (0.03, 0.0), (0.0, 0.03), (-0.02, -0.02))),
        # pickup from the lightest grips the pads carry with the TO's margin: 0.5 kg from 3.2 N, 1 kg from 6.3 N (a
        # gentle reference, < 7 N), 2 kg from 12.4 N
        BoxPickupGrid(forces_n=(3.5, 5.0, 6.5, *_LOCAL_FORCES[2:]), box_offsets_m=((0.0, 0.0), (0.02, 0.02))),
    ), fct_training=PPOSettings(num_envs=64, iterations=0, imitation_rounds=3),
        rollouts=RolloutConfig(episodes=12, episodes_per_shard=6, simulations_per_batch=6, recorder="teacher"),
        release=ReleaseConfig(name="g1-force-local"), vla=VlaTrainingConfig(steps=_LOCAL_VLA_STEPS)),
    "bench": Preset(name="bench", to_generation=_to(
        WipeGrid(forces_n=_BENCH_FORCES, table_heights_m=(0.66, 0.67, 0.68), stroke_angles_deg=(-20.0, 0.0, 20.0)),
        ShelfPushGrid(forces_n=_BENCH_FORCES, box_offsets_m=_SHELF_POSITIONS),
        BoxPickupGrid(forces_n=(3.5, 5.0, 6.5, *_BENCH_FORCES[6:]),
                      box_offsets_m=((0.0, 0.0), (0.02, 0.0), (-0.02, 0.0), (0.0, 0.02), (0.0, -0.02))),
    ), fct_training=_BENCH_TRAINING, fct_training_by_skill={"shelf_push": _BENCH_SHELF_TRAINING},
        rollouts=RolloutConfig(episodes=_BENCH_EPISODES, episodes_per_shard=5, simulations_per_batch=5,
                               recorder="FCT"),
        release=ReleaseConfig(name="g1-force-bench"),
        vla=VlaTrainingConfig(variants=tuple(VARIANTS), steps=_BENCH_VLA_STEPS, seeds=_COMPARED_SEEDS)),
    "paper": Preset(name="paper", to_generation=_to(
        WipeGrid(forces_n=_PAPER_FORCES, table_heights_m=(0.66, 0.665, 0.67, 0.675, 0.68),
                 stroke_angles_deg=(-25.0, -12.5, 0.0, 12.5, 25.0)),
        ShelfPushGrid(forces_n=_PAPER_FORCES, box_offsets_m=_SHELF_POSITIONS),
        BoxPickupGrid(forces_n=_PAPER_FORCES, box_offsets_m=tuple((dx, dy) for dx in (-0.02, 0.0, 0.02)
                                                                   for dy in (-0.02, 0.0, 0.02))),
    ), fct_training=PPOSettings(num_envs=4096, iterations=5000),
        rollouts=RolloutConfig(episodes=3000, episodes_per_shard=50, simulations_per_batch=25),
        release=ReleaseConfig(name="g1-force"),
        vla=VlaTrainingConfig(variants=tuple(VARIANTS), steps=40_000, seeds=_COMPARED_SEEDS)),
}


def get_preset(name: str) -> Preset:
    if name not in PRESETS:
        raise ConfigError(f"unknown preset {name!r} (allowed: {', '.join(PRESET_NAMES)})")
    return PRESETS[name]
