"""The paper's Table I (force-tracking MAE +- std per target level, skill and variant) and force-map figures, from
the per-episode records of ``evaluate_force_tracking``."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from opt2vla.control.force_tracking import TARGET_FORCES_N, summarize  # noqa: E402
from opt2vla.skills import get_skill  # noqa: E402

PAPER_FCT_AVG_MAE_N = {"wipe": 1.7, "shelf_push": 4.2, "box_pickup": 0.9}


def force_tracking_table(results: dict[str, dict[str, dict]]) -> dict:
    """``{skill: {controller: {"5"|"10"|"15"|"20"|"avg": {mae_n, std_n, success_rate, fall_rate, episodes}}}}``
    (controllers: ``replay``, ``teacher``, the variants); "avg" pools the four target levels."""
    table: dict = {}
    for skill, by_variant in results.items():
        for variant, result in by_variant.items():
            at_targets = [e for e in result["records"] if e["target_force_n"] in TARGET_FORCES_N]
            cells = {f"{f:g}": [e for e in at_targets if e["target_force_n"] == f] for f in TARGET_FORCES_N}
            cells["avg"] = at_targets
            table.setdefault(skill, {})[variant] = {
                key: {k: summary[k] for k in ("mae_n", "std_n", "success_rate", "fall_rate", "episodes")}
                for key, summary in ((key, summarize(episodes)) for key, episodes in cells.items())}
    return table


def _percent(value: float | None) -> str:
    return "n/a" if value is None else f"{100 * value:.0f} %"


def _cell(value: dict) -> str:
    return "n/a" if value["mae_n"] is None else f"{value['mae_n']:.1f} ± {value['std_n']:.1f}"


def table_markdown(table: dict) -> str:
    keys = [f"{f:g}" for f in TARGET_FORCES_N] + ["avg"]
    lines = ["| Task | Controller | " + " | ".join(f"{k} N" if k != "avg" else "Avg." for k in keys)
             + " | Success | Falls | Paper FCT avg. |", "|---" * (len(keys) + 5) + "|"]
    for skill, by_variant in table.items():
        for variant, row in by_variant.items():
            paper = f"{PAPER_FCT_AVG_MAE_N[skill]:.1f}" if variant == "FCT" else ""
            lines.append(f"| {get_skill(skill).title} | {variant} | " + " | ".join(_cell(row[k]) for k in keys)
                         + f" | {_percent(row['avg']['success_rate'])} | {_percent(row['avg']['fall_rate'])}"
                         + f" | {paper} |")
    note = ("MAE ± std of |measured − target| palm normal force in N over the sustained contact (pickup: the final "
            "2 s of holding), pooled over time steps and episodes. Success and falls: over the same episodes "
            "(the skill's appendix test). Controllers: `replay` = the TO command open loop, `teacher` = the "
            "privileged feedback teacher, MO / FC / FCT = the deployable students.")
    return "\n".join(lines) + f"\n\n{note}\n"


def plot_force_distributions(results: dict[str, dict[str, dict]], out: Path) -> Path:
    """Per skill: the episode-mean measured force at every commanded level, one box per variant, and the ideal line."""
    skills = list(results)
    fig, axes = plt.subplots(1, len(skills), figsize=(6 * len(skills), 4), squeeze=False)
    for ax, skill in zip(axes[0], skills, strict=True):
        variants = list(results[skill])
        levels = sorted({e["target_force_n"] for r in results[skill].values() for e in r["records"]})
        width = 0.8 * (min(np.diff(levels)) if len(levels) > 1 else 1.0) / len(variants)
        for k, variant in enumerate(variants):
            episodes = results[skill][variant]["records"]
            data = [[e["measured_mean_n"] for e in episodes if e["target_force_n"] == f and e["measured_mean_n"]
                     is not None] or [np.nan] for f in levels]
            positions = np.array(levels) + (k - (len(variants) - 1) / 2) * width
            boxes = ax.boxplot(data, positions=positions, widths=width, patch_artist=True, showfliers=False,
                               manage_ticks=False)
            for patch in boxes["boxes"]:
                patch.set_facecolor(f"C{k}")
            ax.plot([], [], color=f"C{k}", lw=6, label=variant)
        ax.plot([0, max(levels)], [0, max(levels)], "k--", lw=1, label="commanded")
        ax.set(title=get_skill(skill).title, xlabel="commanded force (N)", ylabel="measured palm force (N)")
        ax.legend()
    fig.tight_layout()
    fig.savefig(out, dpi=110)
    plt.close(fig)
    return out


def plot_pickup_fits(by_variant: dict[str, dict], out: Path) -> Path:
    """Pickup: realized vs commanded grip force per box mass, with least-squares lines (the paper's pickup map)."""
    fig, axes = plt.subplots(1, len(by_variant), figsize=(5 * len(by_variant), 4), squeeze=False, sharey=True)
    for ax, (variant, result) in zip(axes[0], by_variant.items(), strict=True):
        episodes = [e for e in result["records"] if e["measured_mean_n"] is not None]
        for k, mass in enumerate(sorted({e["scene"]["box_mass_kg"] for e in episodes})):
            points = np.array([(e["target_force_n"], e["measured_mean_n"]) for e in episodes
                               if e["scene"]["box_mass_kg"] == mass])
            ax.scatter(points[:, 0], points[:, 1], s=12, color=f"C{k}")
            if len(np.unique(points[:, 0])) > 1:
                slope, intercept = np.polyfit(points[:, 0], points[:, 1], 1)
                xs = np.array([points[:, 0].min(), points[:, 0].max()])
                ax.plot(xs, slope * xs + intercept, color=f"C{k}",
                        label=f"{mass:g} kg: {slope:.2f} F + {intercept:.1f}")
        top = max((e["target_force_n"] for e in episodes), default=1.0)
        ax.plot([0, top], [0, top], "k--", lw=1)
        ax.set(title=f"Box pickup, {variant}", xlabel="commanded grip force (N)", ylabel="realized grip force (N)")
        ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(out, dpi=110)
    plt.close(fig)
    return out
