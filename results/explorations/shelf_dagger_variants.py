"""Exploration, not a factory command: a local shelf FCT student distilled with one change to DAgger, then scored by
the evaluation protocol (reset noise only, seed 0, the library's trajectories at 5/10/15/20 N). The preset's
settings otherwise (`stage fct --preset local`: 64 envs, 3 rounds of 1000 steps, seed 0). Changes (``none``: the
preset's student, the baseline of the same run):

* ``weighted``: the regression's squared error weighted 5x on the samples where the reference asks the pushing hand
  for force, so the fit is most precise where the force is set;
* ``integrating``: where a student drives, the teacher's force integral keeps integrating the measured force error
  instead of following the executed action (``PrivilegedTeacher.follow``), so a hovering hand gets labels that push
  by the integral's whole accumulated amount rather than one step's increment;
* ``residual``: the actor outputs its correction of the last executed action (``action_history``'s newest sample is
  added to the MLP's output), so holding the action is exact and the regression fits only the teacher's correction,
  which under ``PrivilegedTeacher.follow`` is the whole label's content;
* ``residual_arms``: the same on the arm joints only (the joints ``follow`` carries; the legs' labels are the TO
  stance, which the actor outputs directly as before).
* ``force_input``: the actor also observes the true palm contact forces (the critic's ``contact_force`` row):
  privileged, not deployable, an upper bound for what any estimate of the contact force from the joint torques
  could give the student.

    OMP_NUM_THREADS=1 .venv/bin/python results/explorations/shelf_dagger_variants.py \
        .factory/store 5309240a weighted .runs/shelf_weighted

Arguments: the store folder, a prefix of the shelf TO library's digest, the change, an output folder, and the
preset whose shelf settings train the student (default ``local``; ``bench``: 256 envs, 3 rounds)."""

import dataclasses
import sys
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import torch
from rsl_rl.models import MLPModel

from opt2vla.control import observations, teacher, training
from opt2vla.control.observations import N_JOINTS, actor_columns
from opt2vla.control.references import ReferenceLibrary
from opt2vla.control.rollout import policy_actor
from opt2vla.control.force_tracking import evaluate_force_tracking
from opt2vla.robot import g1_constants as g1
from schemas.control import PPOSettings, Variant
from schemas.presets import get_preset

PUSHING_HAND_FORCE = actor_columns(Variant.FCT)["ref_contact_force"].start + 1  # the right hand's column
FORCE_SAMPLE_WEIGHT = 5.0
LAST_ACTION = slice(actor_columns(Variant.FCT)["action_history"].stop - N_JOINTS,
                    actor_columns(Variant.FCT)["action_history"].stop)
RESIDUAL_JOINTS = torch.ones(N_JOINTS)  # 1 where the actor outputs a correction of its last action


class ResidualExport(torch.nn.Module):
    """The exported actor plus the last action it reads from its raw observation vector."""

    def __init__(self, inner: torch.nn.Module):
        super().__init__()
        self.inner, self.start, self.stop = inner, LAST_ACTION.start, LAST_ACTION.stop
        self.register_buffer("mask", RESIDUAL_JOINTS.clone())

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.inner(x) + self.mask * x[:, self.start:self.stop]


class ResidualMLPModel(MLPModel):
    """rsl-rl's MLP actor whose mean is the last executed action plus the MLP's output."""

    def forward(self, obs, masks=None, hidden_state=None, stochastic_output=False):
        mean = self.mlp(self.get_latent(obs, masks, hidden_state)) + RESIDUAL_JOINTS * obs["policy"][..., LAST_ACTION]
        if stochastic_output:
            self.distribution.update(mean)
            return self.distribution.sample()
        return self.distribution.deterministic_output(mean)

    def as_jit(self):
        return ResidualExport(super().as_jit())

    def as_onnx(self, verbose: bool):
        inner = super().as_onnx(verbose)
        export = ResidualExport(inner)
        export.get_dummy_inputs, export.input_names, export.output_names = (
            inner.get_dummy_inputs, inner.input_names, inner.output_names)
        return export


RUNNER_CONFIG = training.runner_config  # the preset's, kept before main() swaps it


def residual_runner_config(settings: PPOSettings) -> dict:
    config = RUNNER_CONFIG(settings)
    config["actor"]["class_name"] = ResidualMLPModel
    return config



def weighted_regress(actor: torch.nn.Module, optimizer: torch.optim.Optimizer, data, target: torch.Tensor,
                     settings: PPOSettings, generator: torch.Generator) -> float:
    """``training._regress`` with the squared error weighted where the pushing hand is asked for force."""
    actor.train()
    loss, steps = torch.tensor(float("nan")), 0
    while steps < settings.imitation_steps:
        for ids in torch.randperm(len(target), generator=generator).split(settings.imitation_batch_size):
            batch = data[ids]
            weight = 1.0 + (FORCE_SAMPLE_WEIGHT - 1.0) * (batch["policy"][:, PUSHING_HAND_FORCE] > 0.1).float()
            loss = (weight[:, None] * (actor(batch) - target[ids]) ** 2).mean() / weight.mean()
            optimizer.zero_grad()
            loss.backward()
            optimizer.step()
            steps += 1
            if steps == settings.imitation_steps:
                break
    return float(loss.detach())


def integrating_follow():
    following = teacher.PrivilegedTeacher.follow

    def follow(self: teacher.PrivilegedTeacher, executed: np.ndarray, ids: np.ndarray) -> None:
        kept = self._force_integral.copy()
        following(self, executed, ids)
        self._force_integral[ids] = kept[ids]

    return follow


def force_observing_table() -> tuple[observations.ObsTerm, ...]:
    """The observation table with the contact force an actor input (placed after the force references)."""
    table = [t for t in observations.OBSERVATION_TABLE if t.name != "contact_force"]
    force = next(t for t in observations.OBSERVATION_TABLE if t.name == "contact_force")
    at = next(i for i, t in enumerate(table) if t.name == "ref_contact_force") + 1
    return (*table[:at], dataclasses.replace(force, actor=True), *table[at:])


def main(store: str, library_prefix: str, change: str, out: str, preset: str = "local") -> None:
    if change == "none":
        pass
    elif change == "weighted":
        training._regress = weighted_regress
    elif change in ("residual", "residual_arms"):
        training.runner_config = residual_runner_config
        if change == "residual_arms":
            RESIDUAL_JOINTS[:] = torch.tensor([name in g1.ARM_JOINT_NAMES for name in g1.JOINT_NAMES]).float()
    elif change == "force_input":
        observations.OBSERVATION_TABLE = force_observing_table()
    elif change == "integrating":
        teacher.PrivilegedTeacher.follow = integrating_follow()
    else:
        raise SystemExit(f"change {change!r}: give none, weighted, integrating, residual, residual_arms or "
                         "force_input")
    (path,) = Path(store, "artifacts", "to_generation").glob(f"{library_prefix}*/library.parquet")
    library = ReferenceLibrary(pq.read_table(path))
    settings = get_preset(preset).fct_settings("shelf_push")
    result = training.train_controller("shelf_push", Variant.FCT, library, settings, Path(out), seed=0)
    print("per round:", {k: [round(x, 4) for x in v] for k, v in result.curves.items() if v}, flush=True)
    scored = evaluate_force_tracking("shelf_push", Variant.FCT, library,
                                     policy_actor(torch.jit.load(str(result.policy_jit))), seed=0)
    held = [e for e in scored["records"] if e["measured_mean_n"] is not None]
    hovering = np.mean([e["measured_mean_n"] < 0.25 * e["target_force_n"] for e in held])
    print(f"{change}: success {scored['success_rate']:.0%}, force MAE {scored['mae_n']:.2f} ± {scored['std_n']:.2f} N, "
          f"falls {scored['fall_rate']:.0%}, hovering (under a quarter of the target) {hovering:.0%} "
          f"of {len(held)} episodes")


if __name__ == "__main__":
    main(*sys.argv[1:6])
