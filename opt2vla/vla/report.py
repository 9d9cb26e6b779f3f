"""The offline pre-screen of the planner variants: a table (JSON, Markdown) and a bar chart."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

METRICS = {"ee_error_cm": "end-effector target error (cm)", "force_mae_n": "force reference MAE (N)",
           "band_agreement": "episodes in the prompt's band"}


def offline_markdown(table: dict[str, dict]) -> str:
    lines = ["| Variant | EE target error (cm) | Force ref. MAE (N) | Band agreement | Held-out episodes | Steps |",
             "|---|---|---|---|---|---|"]
    for variant, row in table.items():
        lines.append(f"| {variant} | {row['ee_error_cm']:.2f} | {row['force_mae_n']:.2f} | "
                     f"{100 * row['band_agreement']:.0f} % | {row['validation_episodes']} | {row['train_steps']} |")
    note = ("First step of each predicted 16-step chunk on the held-out episodes (every 5th frame), against the "
            "recorded command; band agreement: the episode's mean predicted force over its command-active frames "
            "lies in the prompt's scoring band for every evaluated hand. An offline pre-screen, not the closed loop.")
    return "\n".join(lines) + f"\n\n{note}\n"


def plot_offline(table: dict[str, dict], out: Path) -> Path:
    variants = list(table)
    fig, axes = plt.subplots(1, len(METRICS), figsize=(4 * len(METRICS), 3))
    for ax, (key, title) in zip(axes, METRICS.items(), strict=True):
        ax.bar(variants, [table[v][key] for v in variants], color="tab:blue")
        ax.set(title=title)
        if key == "band_agreement":
            ax.set_ylim(0, 1)
    fig.tight_layout()
    fig.savefig(out, dpi=100)
    plt.close(fig)
    return out
