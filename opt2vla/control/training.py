"""Training a force-tracking controller with rsl-rl's PPO, with curves and TorchScript/ONNX exports."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import torch  # noqa: E402
from rsl_rl.runners import OnPolicyRunner  # noqa: E402

from opt2vla.control.env import ForceTrackingEnv  # noqa: E402
from opt2vla.control.observations import OBS_GROUPS  # noqa: E402
from opt2vla.control.references import ReferenceLibrary  # noqa: E402
from schemas.control import ControlEnvConfig, PPOSettings, Variant  # noqa: E402


def runner_config(settings: PPOSettings) -> dict:
    """rsl-rl 5.x runner configuration (actor/critic/algorithm layout; the critic reads the privileged group)."""
    mlp = {"hidden_dims": list(settings.hidden_dims), "activation": "elu"}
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


@dataclass
class TrainingResult:
    checkpoint: Path
    policy_jit: Path
    policy_onnx: Path
    curves_png: Path
    curves: dict[str, list[float]] = field(default_factory=dict)


def train_controller(skill: str, variant: Variant, library: ReferenceLibrary, settings: PPOSettings, out_dir: Path,
                     seed: int = 0, env_config: ControlEnvConfig | None = None) -> TrainingResult:
    torch.manual_seed(seed)
    out_dir.mkdir(parents=True, exist_ok=True)
    env = ForceTrackingEnv(skill, library, variant, settings.num_envs, env_config, seed=seed)
    curves: dict[str, list[float]] = {"reward_per_step": [], "contact_force_error_n": [], "fall_rate": []}
    try:
        runner = OnPolicyRunner(env, runner_config(settings), log_dir=None, device="cpu")
        for _ in range(settings.iterations):
            env.stats.clear()
            runner.learn(num_learning_iterations=1)
            for key in curves:
                curves[key].append(env.stats.mean(key))
        checkpoint = out_dir / "checkpoint.pt"
        runner.save(str(checkpoint))
        runner.export_policy_to_jit(str(out_dir), "policy.pt")
        runner.export_policy_to_onnx(str(out_dir), "policy.onnx")
    finally:
        env.close()
    png = plot_curves(curves, f"{skill} {variant.value}", out_dir / "training_curves.png")
    return TrainingResult(checkpoint, out_dir / "policy.pt", out_dir / "policy.onnx", png, curves)


def plot_curves(curves: dict[str, list[float]], title: str, out: Path) -> Path:
    fig, axes = plt.subplots(1, len(curves), figsize=(4 * len(curves), 3))
    for ax, (name, values) in zip(axes, curves.items(), strict=True):
        ax.plot(range(1, len(values) + 1), values)
        ax.set(xlabel="PPO iteration", title=name)
    fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(out, dpi=100)
    plt.close(fig)
    return out
