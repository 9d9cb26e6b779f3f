"""Human summary of a reference library: a figure per skill and a short markdown report."""

from __future__ import annotations

from collections import Counter
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pyarrow as pa  # noqa: E402

from opt2vla.robot import g1_constants as g1  # noqa: E402
from opt2vla.skills.success import evaluated_hands  # noqa: E402
from opt2vla.trajopt.library import summary_stats  # noqa: E402
from opt2vla.trajopt.robot import trajopt_robot  # noqa: E402


def plot_library(skill: str, knots: pa.Table, out: Path) -> Path:
    """Prescribed vs optimized hand force over time (one line per trajectory, coloured by target) and the peak
    torque of every joint against its limit."""
    fig, (ax_force, ax_torque) = plt.subplots(1, 2, figsize=(13, 4.2), gridspec_kw={"width_ratios": [1, 1.3]})
    ids = np.asarray(knots.column("trajectory_id").to_pylist())
    t = np.asarray(knots.column("t_s").to_pylist())
    target = np.asarray(knots.column("target_force_n").to_pylist())
    force = np.asarray(knots.column("hand_normal_force_n").to_pylist()).reshape(-1, 2)
    ref = np.asarray(knots.column("hand_force_ref_n").to_pylist()).reshape(-1, 2)
    u = np.asarray(knots.column("u").to_pylist()) if knots.num_rows else np.zeros((0, 29))
    cmap = plt.get_cmap("viridis")
    for tid in dict.fromkeys(ids):
        rows = ids == tid
        colour = cmap(target[rows][0] / 20.0)
        for hand in evaluated_hands(skill):
            ax_force.plot(t[rows], ref[rows, hand], color=colour, lw=2.5, alpha=0.35)
            ax_force.plot(t[rows], force[rows, hand], color=colour, lw=0.9, ls="--")
    ax_force.set(xlabel="time (s)", ylabel="hand normal force (N)",
                 title=f"{skill}: prescribed (thick) vs optimized (dashed)")
    peak = np.abs(u).max(axis=0) / trajopt_robot().torque_limits if len(u) else np.zeros(29)
    ax_torque.bar(range(29), peak, color=["tab:red" if p > 0.9 else "tab:blue" for p in peak])
    ax_torque.axhline(1.0, color="k", lw=1, ls=":")
    ax_torque.set_xticks(range(29), [j.replace("_joint", "") for j in g1.JOINT_NAMES], rotation=90, fontsize=7)
    ax_torque.set(ylabel="peak |u| / limit", ylim=(0, 1.1), title="torque usage against limits")
    fig.colorbar(plt.cm.ScalarMappable(norm=plt.Normalize(0, 20), cmap=cmap), ax=ax_force, label="target force (N)")
    fig.tight_layout()
    fig.savefig(out, dpi=110)
    plt.close(fig)
    return out


def markdown_summary(skill: str, stats: pa.Table) -> str:
    s = summary_stats(stats)
    reasons = Counter(r for r, v in zip(stats.column("reason").to_pylist(), stats.column("valid").to_pylist(),
                                        strict=True) if not v)
    lines = [
        f"# TO reference library: {skill}",
        "",
        "| trajectories | valid | converged & valid | median solve (s) | p95 solve (s) | max force error (N) |",
        "| ---: | ---: | ---: | ---: | ---: | ---: |",
        f"| {s['trajectories']} | {s['valid']} | {s['converged_valid_fraction']:.1%} | {s['median_solve_s']:.3f} "
        f"| {s['p95_solve_s']:.3f} | {s['max_hand_force_error_n']:.4f} |",
    ]
    if reasons:
        lines += ["", "| invalid because | trajectories |", "| --- | ---: |"]
        lines += [f"| {reason} | {n} |" for reason, n in reasons.most_common()]
    return "\n".join(lines) + "\n"
