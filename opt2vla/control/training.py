"""Training a force-tracking controller with rsl-rl's PPO, with curves and TorchScript/ONNX exports."""

from __future__ import annotations

import copy
import math
from dataclasses import dataclass, field
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import torch  # noqa: E402
from rsl_rl.runners import OnPolicyRunner  # noqa: E402
from tensordict import TensorDict  # noqa: E402

from opt2vla.control.env import ForceTrackingEnv  # noqa: E402
from opt2vla.control.force_tracking import evaluate_force_tracking  # noqa: E402
from opt2vla.control.observations import OBS_GROUPS  # noqa: E402
from opt2vla.control.references import ReferenceLibrary  # noqa: E402
from schemas.control import ControlEnvConfig, PPOSettings, Variant  # noqa: E402
from schemas.dataset import MEAN_FORCE_TOLERANCE_N  # noqa: E402


def runner_config(settings: PPOSettings) -> dict:
    """rsl-rl 5.x runner configuration (actor/critic/algorithm layout; the critic reads the privileged group)."""
    mlp = {"hidden_dims": list(settings.hidden_dims), "activation": "elu",
           "obs_normalization": settings.obs_normalization}
    return {
        "num_steps_per_env": settings.num_steps_per_env,
        "save_interval": 10**9,
        "obs_groups": OBS_GROUPS,
        "actor": {"class_name": "MLPModel", **mlp,
                  "distribution_cfg": {"class_name": "GaussianDistribution", "init_std": settings.init_noise_std}},
        "critic": {"class_name": "MLPModel", **mlp},
        "algorithm": {
            "class_name": "PPO", "num_learning_epochs": settings.num_learning_epochs,
            "num_mini_batches": settings.num_mini_batches, "learning_rate": settings.learning_rate,
            "schedule": "adaptive", "desired_kl": settings.desired_kl, "gamma": settings.gamma, "lam": settings.lam,
            "clip_param": settings.clip_param, "entropy_coef": settings.entropy_coef,
        },
    }


PPO_CURVES = ("reward_per_step", "contact_force_error_n", "fall_rate")
IMITATION_CURVES = ("imitation_action_mse", "imitation_success_rate", "imitation_success_at_force_rate",
                    "imitation_force_error_n")
TEACHER_SHARE = 0.5
"""DAgger round r drives this share ** r of the environments by the teacher (all in the first round)."""
SELECTION_SEED_OFFSET = 7919
"""The DAgger round selection's reset noise is drawn with the training seed plus this (not the evaluation's seed)."""


@dataclass
class TrainingResult:
    checkpoint: Path
    policy_jit: Path
    policy_onnx: Path
    curves_png: Path
    curves: dict[str, list[float]] = field(default_factory=dict)
    imitation_mse: float | None = None


def imitate_teacher(runner: OnPolicyRunner, env: ForceTrackingEnv, settings: PPOSettings,
                    generator: torch.Generator, seed: int = 0) -> dict[str, list[float]]:
    """DAgger from the privileged feedback teacher (``env.teacher_action``, ``teacher.py``): the first round executes
    the teacher's action (with noise), later rounds the student's own in a growing share of the environments (half,
    then three quarters, ...), and the teacher labels every visited state; the actor's mean is regressed on all of
    them after each round. The teacher corrects a state off the reference (the open-loop TO command does not, so a
    student imitating it inherits the open-loop failures). The variant sets the teacher's loops: MO imitates it
    without its force loop and TO torque feedforward, FC with the force loop only, FCT with both (the TO torque
    supervision). The student's inputs stay the deployable actor observations (no TO joints, no contact force).

    After each round the actor is scored by the evaluation protocol (one episode per reference trajectory, reset
    noise only, another seed than the evaluation's) and the round ranked first by :func:`selection_rank` is kept:
    the closed loop is very sensitive to small action errors, and more rounds do not reliably improve it.

    Written by hand because rsl-rl's distillation trains a student from a teacher *network* on the student's own
    rollouts; here the teacher is a controller with its own state (the integrators), called once per step.
    Returns, per round, the mean squared action error, the task success and the force error (N) of the score."""
    actor = runner.alg.actor
    optimizer = torch.optim.Adam(actor.mlp.parameters(), lr=settings.imitation_learning_rate)
    aggregate = DaggerData(settings.imitation_rounds * env.max_episode_length * env.num_envs, actor.obs_groups)
    curves: dict[str, list[float]] = {key: [] for key in IMITATION_CURVES}
    best: tuple[float, float] | None = None
    best_state: dict | None = None
    for round_ in range(settings.imitation_rounds):
        actor.eval()
        collect_dagger_round(env, actor, TEACHER_SHARE ** round_, settings.imitation_action_noise, generator,
                             aggregate)
        data, target = aggregate.observations, aggregate.labels
        if round_ == 0:
            actor.update_normalization(data)
        curves["imitation_action_mse"].append(_regress(actor, optimizer, data, target, settings, generator))
        score = selection_score(actor, env, seed + SELECTION_SEED_OFFSET)
        curves["imitation_success_rate"].append(score["success_rate"])
        curves["imitation_success_at_force_rate"].append(success_at_force_rate(score["records"]))
        curves["imitation_force_error_n"].append(score["mae_n"] if score["mae_n"] is not None else math.inf)
        rank = selection_rank(curves["imitation_success_at_force_rate"][-1], curves["imitation_force_error_n"][-1])
        kept = best is None or rank <= best
        if kept:
            best, best_state = rank, copy.deepcopy(actor.state_dict())
        print(f"DAgger round {round_ + 1}/{settings.imitation_rounds}: {len(target)} samples, action MSE "
              f"{curves['imitation_action_mse'][-1]:.5f}, success {score['success_rate']:.0%} "
              f"({curves['imitation_success_at_force_rate'][-1]:.0%} at the force), force error "
              f"{curves['imitation_force_error_n'][-1]:.2f} N{' (best so far)' if kept else ''}",
              flush=True)  # the flows log prints: this is the stage's progress
    actor.load_state_dict(best_state)
    actor.obs_normalization = False  # freeze the input statistics: PPO's rollouts must not shift what was imitated
    env.reset_all()
    return curves


class DaggerData:
    """Every DAgger round's visited observations (the groups the student reads) and the teacher's labels, in one
    block allocated for all rounds and filled in order. Per-step copies joined per round, then again over the
    rounds, held each sample two to three times: a 256-env bench shelf training peaked at 13-15 GB."""

    def __init__(self, capacity: int, groups: list[str]):
        self.capacity, self.groups, self.size = capacity, groups, 0
        self._observations: TensorDict | None = None
        self._labels = torch.empty(0)

    def add(self, observations: TensorDict, labels: torch.Tensor) -> None:
        n = len(labels)
        if self.size + n > self.capacity:
            raise ValueError(f"DAgger data full: {self.size} + {n} samples exceed the {self.capacity} allocated")
        if self._observations is None:  # allocated at the first step, when the groups' widths are known
            self._observations = TensorDict({g: torch.empty(self.capacity, observations[g].shape[1])
                                             for g in self.groups}, batch_size=[self.capacity])
            self._labels = torch.empty(self.capacity, labels.shape[1])
        self._observations[self.size:self.size + n] = observations.select(*self.groups)
        self._labels[self.size:self.size + n] = labels
        self.size += n

    @property
    def observations(self) -> TensorDict:
        """The samples so far (views, no copy)."""
        if self._observations is None:
            raise ValueError("no DAgger sample yet")
        return self._observations[:self.size]

    @property
    def labels(self) -> torch.Tensor:
        return self._labels[:self.size]


def collect_dagger_round(env: ForceTrackingEnv, student: torch.nn.Module, teacher_share: float, action_noise: float,
                         generator: torch.Generator, data: DaggerData) -> None:
    """One episode per env from a fresh reset plus Gaussian action noise, the first ``teacher_share`` of the envs
    driven by the teacher and the others by ``student`` (DAgger's mixture: the data stays near the states a good
    controller visits while covering the student's own); adds every visited observation and the teacher's action
    at it (its label) to ``data``. Where the student drives, the teacher's integrators follow the executed action
    (``PrivilegedTeacher.follow``), so each label is a correction of what the student did."""
    obs = env.reset_all()
    by_teacher = (torch.arange(env.num_envs) < round(teacher_share * env.num_envs))[:, None]
    by_student = np.flatnonzero(~by_teacher[:, 0].numpy())
    with torch.inference_mode():
        for _ in range(env.max_episode_length):
            label = torch.from_numpy(env.teacher_action()).float()  # once per step: the teacher has state
            data.add(obs, label)
            executed = torch.where(by_teacher, label, student(obs)) if by_student.size else label
            executed = executed + action_noise * torch.randn(label.shape, generator=generator)
            if by_student.size:
                env.teacher_follows(executed.numpy(), by_student)
            obs, *_ = env.step(executed)


def selection_score(actor: torch.nn.Module, env: ForceTrackingEnv, seed: int) -> dict:
    """The evaluation protocol's task success and force MAE of ``actor`` on every trajectory of ``env``'s library
    (reset noise only): what picks the DAgger round that is kept. Every trajectory, not only the evaluation's force
    levels: a local wipe round kept for 42 % on the 12 episodes at those levels succeeded 17 % on all 24 (another
    reset seed), and two rounds before it 54 %."""
    def act(_: ForceTrackingEnv, obs: TensorDict) -> torch.Tensor:
        with torch.inference_mode():
            return actor(obs)

    actor.eval()
    return evaluate_force_tracking(env.skill, env.variant, env.library, act, seed=seed, targets=None)


def success_at_force_rate(records: list[dict]) -> float:
    """The share of scored episodes that pass the skill's test with their sustained-contact mean force within the
    closed-loop protocol's mean-force tolerance of the target: what the VLA hierarchy's joint success asks of the
    controller (an episode that never reached its sustained window fails)."""
    passed = [r["success"] and r["measured_mean_n"] is not None
              and abs(r["measured_mean_n"] - r["target_force_n"]) <= MEAN_FORCE_TOLERANCE_N for r in records]
    return float(np.mean(passed)) if passed else 0.0


def selection_rank(success_at_force: float, force_error_n: float) -> tuple[float, float]:
    """Lower is better: the most episodes successful at the force, then the lowest force error. Task success alone
    kept a bench shelf round at 96 % success and 14.3 N force error over one at 83 % and 4.9 N."""
    return -success_at_force, force_error_n


def _regress(actor: torch.nn.Module, optimizer: torch.optim.Optimizer, data: TensorDict, target: torch.Tensor,
             settings: PPOSettings, generator: torch.Generator) -> float:
    """``settings.imitation_steps`` Adam steps on shuffled mini-batches; returns the last batch's loss."""
    actor.train()
    loss = torch.tensor(float("nan"))
    steps = 0
    while steps < settings.imitation_steps:
        for ids in torch.randperm(len(target), generator=generator).split(settings.imitation_batch_size):
            loss = torch.nn.functional.mse_loss(actor(data[ids]), target[ids])
            optimizer.zero_grad()
            loss.backward()
            optimizer.step()
            steps += 1
            if steps == settings.imitation_steps:
                break
    return float(loss.detach())


def learn(runner: OnPolicyRunner, iterations: int) -> None:
    """``iterations`` PPO iterations, counted: rsl-rl's ``learn`` leaves ``current_learning_iteration`` at the last
    iteration's index, so repeated calls would start at the same index and a checkpoint would record it."""
    start = runner.current_learning_iteration
    runner.learn(num_learning_iterations=iterations)
    runner.current_learning_iteration = start + iterations


def fit_critic(runner: OnPolicyRunner, iterations: int) -> None:
    """PPO iterations that move only the critic: the actor's parameters get no gradient, so Adam leaves them."""
    actor = runner.alg.actor
    for parameter in actor.parameters():
        parameter.requires_grad_(False)
    try:
        learn(runner, iterations)
    finally:
        for parameter in actor.parameters():
            parameter.requires_grad_(True)


def train_controller(skill: str, variant: Variant, library: ReferenceLibrary, settings: PPOSettings, out_dir: Path,
                     seed: int = 0, env_config: ControlEnvConfig | None = None) -> TrainingResult:
    torch.manual_seed(seed)
    out_dir.mkdir(parents=True, exist_ok=True)
    env = ForceTrackingEnv(skill, library, variant, settings.num_envs, env_config, seed=seed)
    curves: dict[str, list[float]] = {key: [] for key in (*IMITATION_CURVES, *PPO_CURVES)}
    threads = torch.get_num_threads()
    torch.set_num_threads(settings.torch_threads)
    try:
        runner = OnPolicyRunner(env, runner_config(settings), log_dir=None, device="cpu")
        if settings.imitation_rounds:
            curves |= imitate_teacher(runner, env, settings, torch.Generator().manual_seed(seed), seed)
        if settings.critic_warmup_iterations:
            fit_critic(runner, settings.critic_warmup_iterations)
        for _ in range(settings.iterations):
            env.stats.clear()
            learn(runner, 1)
            for key in PPO_CURVES:
                curves[key].append(env.stats.mean(key))
        checkpoint = out_dir / "checkpoint.pt"
        runner.save(str(checkpoint))
        runner.export_policy_to_jit(str(out_dir), "policy.pt")
        runner.export_policy_to_onnx(str(out_dir), "policy.onnx")
    finally:
        torch.set_num_threads(threads)
        env.close()
    png = plot_curves(curves, f"{skill} {variant.value}", out_dir / "training_curves.png")
    imitation = curves["imitation_action_mse"]
    return TrainingResult(checkpoint, out_dir / "policy.pt", out_dir / "policy.onnx", png, curves,
                          imitation[-1] if imitation else None)


def plot_curves(curves: dict[str, list[float]], title: str, out: Path) -> Path:
    """One panel per non-empty curve: the imitation rounds' action error, then the PPO iterations' curves."""
    shown = {name: values for name, values in curves.items() if values} or {"no training steps": []}
    fig, axes = plt.subplots(1, len(shown), figsize=(4 * len(shown), 3), squeeze=False)
    for ax, (name, values) in zip(axes[0], shown.items(), strict=True):
        ax.plot(range(1, len(values) + 1), values, marker="o" if len(values) < 10 else None)
        ax.set(xlabel="DAgger round" if name.startswith("imitation_") else "PPO iteration", title=name)
    fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(out, dpi=100)
    plt.close(fig)
    return out
