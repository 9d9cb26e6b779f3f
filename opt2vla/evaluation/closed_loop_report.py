"""Tables II-IV of the paper and the failure breakdown from scored closed-loop episodes.

``Scores`` = ``{row: {skill: {band: [EpisodeScore, ...]}}}``, a row being a VLA variant or an oracle. Success rates
are over every episode (early-terminated and windowless ones included); ``band`` is Table III's cumulative
"+ band" (task gate and prompt band), ``joint`` adds the mean-force gate.
"""

from __future__ import annotations

import json
from collections import Counter
from collections.abc import Callable, Sequence
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from opt2vla.evaluation.protocol import (  # noqa: E402
    EpisodeScore,
    overall_tracking_errors,
    success_rates,
    tracking_errors,
)
from opt2vla.evaluation.score import palm_error_series, palm_force_series  # noqa: E402
from opt2vla.evaluation.uncertainty import PairedTest, pool_seeds, wilson_interval  # noqa: E402
from opt2vla.skills import get_skill  # noqa: E402
from opt2vla.skills.success import evaluated_hands  # noqa: E402

Scores = dict[str, dict[str, dict[str, list[EpisodeScore]]]]
PAPER_C7_JOINT = {"box_pickup": 0.767, "shelf_push": 0.70, "wipe": 1.0, "overall": 0.822}


def _tuples(value):
    return tuple(_tuples(v) for v in value) if isinstance(value, list) else value


def load_scores(paths: Sequence[Path]) -> Scores:
    """The rows of ``closed_loop_episodes.json`` files (as ``opt2vla eval vla`` writes them); a row named in two
    files is taken from the first."""
    scores: Scores = {}
    for path in paths:
        for row, by_skill in json.loads(Path(path).read_text()).items():
            scores.setdefault(row, {skill: {band: [EpisodeScore(**{k: _tuples(v) for k, v in e.items() if k != "joint"})
                                                   for e in episodes] for band, episodes in by_band.items()}
                                        for skill, by_band in by_skill.items()})
    return scores


def _rates(scores: list[EpisodeScore]) -> dict:
    r = success_rates(scores)
    return {"task": r.task, "band": r.task_band, "joint": r.joint, "episodes": r.episodes,
            "joint_ci95": list(wilson_interval(sum(s.joint for s in scores), len(scores))),
            "terminated_early": r.terminated_early}


def closed_loop_table(scores: Scores) -> dict:
    """``{row: {skill: {gentle|firm|strong|avg: {task, band, joint, joint_ci95, ...}}, "overall": {...}}}``
    (``joint_ci95``: the Wilson 95 % interval, ``uncertainty.wilson_interval``), a planner's training seeds pooled
    (``uncertainty.pool_seeds``): its ``overall`` says how many it pools (``seeds``) and, with several, each seed's
    joint rate (``joint_by_seed``) and their standard deviation (``joint_std``)."""
    pooled_scores, runs = pool_seeds(scores)
    table: dict = {}
    for row, by_skill in pooled_scores.items():
        everything = []
        for skill, by_band in by_skill.items():
            cells = {band: _rates(s) for band, s in by_band.items()}
            pooled = [s for band_scores in by_band.values() for s in band_scores]
            table.setdefault(row, {})[skill] = cells | {"avg": _rates(pooled)}
            everything += pooled
        overall = table[row]["overall"] = _rates(everything) | {"seeds": len(runs[row])}
        if len(runs[row]) > 1:
            by_seed = {m: success_rates([s for b in scores[m].values() for e in b.values() for s in e]).joint
                       for m in runs[row]}
            overall |= {"joint_by_seed": by_seed, "joint_std": float(np.std(list(by_seed.values())))}
    return table


def tracking_table(scores: Scores) -> dict:
    """Table IV: ``{row: {skill | "overall": {mae_n, mean_force_error_n, episodes}}}`` over the episodes with a
    window, a planner's training seeds pooled."""
    table: dict = {}
    for row, by_skill in pool_seeds(scores)[0].items():
        per_skill = {skill: tracking_errors([s for b in by_band.values() for s in b])
                     for skill, by_band in by_skill.items()}
        per_skill["overall"] = overall_tracking_errors(list(per_skill.values()))
        table[row] = {k: {"mae_n": e.mae_n, "mean_force_error_n": e.mean_force_error_n, "episodes": e.episodes}
                      for k, e in per_skill.items()}
    return table


def failure_breakdown(scores: Scores, row: str) -> dict[str, int]:
    """Episodes of ``row`` by the first gate they miss (``joint`` for the successful ones)."""
    counts = Counter(s.first_unmet or "joint" for by_band in scores[row].values() for b in by_band.values()
                     for s in b)
    return {gate: counts.get(gate, 0) for gate in ("task", "band", "mean_force", "joint")}


def _pct(value: float) -> str:
    return f"{100 * value:.1f}"


def _num(value: float | None) -> str:
    return "n/a" if value is None else f"{value:.2f}"


def markdown(table: dict, tracking: dict, tests: Sequence[PairedTest] = ()) -> str:
    """Tables II-IV, then the paired test of each ordering the paper claims (``uncertainty.ordering_tests``)."""
    skills = [s for s in next(iter(table.values())) if s != "overall"]
    lines = ["### Joint success rate (%), Table II", "",
             "| Row | " + " | ".join(get_skill(s).title for s in skills) + " | Overall | 95 % CI (Wilson) | n |",
             "|---" * (len(skills) + 4) + "|"]
    for row, by_skill in table.items():
        overall = by_skill["overall"]
        low, high = overall["joint_ci95"]
        seeds = f" ({overall['seeds']} seeds, ± {_pct(overall['joint_std'])})" if "joint_std" in overall else ""
        lines.append(f"| {row} | " + " | ".join(_pct(by_skill[s]["avg"]["joint"]) for s in skills)
                     + f" | {_pct(overall['joint'])}{seeds} | {_pct(low)}–{_pct(high)} | {overall['episodes']} |")
    lines += ["", "### Per prompt (task / + band / joint, %), Table III", "",
              "| Row | Task | Gentle | Firm | Strong | Avg. |", "|---|---|---|---|---|---|"]
    for row, by_skill in table.items():
        for s in skills:
            cells = [" / ".join(_pct(by_skill[s][b][k]) for k in ("task", "band", "joint"))
                     for b in ("gentle", "firm", "strong", "avg")]
            lines.append(f"| {row} | {get_skill(s).title} | " + " | ".join(cells) + " |")
    lines += ["", "### Force tracking over the command windows (N), Table IV", "",
              "| Row | " + " | ".join(f"{get_skill(s).title} MAE / mean err. / n" for s in skills)
              + " | Overall MAE / mean err. / n |", "|---" * (len(skills) + 2) + "|"]
    for row, by_skill in tracking.items():
        cells = [f"{_num(by_skill[s]['mae_n'])} / {_num(by_skill[s]['mean_force_error_n'])} / "
                 f"{by_skill[s]['episodes']}" for s in [*skills, "overall"]]
        lines.append(f"| {row} | " + " | ".join(cells) + " |")
    note = ("Scored with the paper's protocol (`opt2vla/evaluation/protocol.py`) from the start of VLA control. "
            "`oracle`: the FCT controller driven by the reference commands; `oracle_teacher`: the privileged "
            "teacher on the same references; `C7_teacher`: C7's commands executed by that teacher (the planner with "
            f"a controller that tracks its commands). Paper's C7 joint SR: {PAPER_C7_JOINT}.")
    if tests:
        lines += ["", "### The paper's orderings, paired over the same episodes", "",
                  *[f"- {test.sentence()}" for test in tests]]
    return "\n".join(lines) + f"\n\n{note}\n"


def plot_heatmaps(scores: Scores, out: Path) -> Path:
    """Episode mean-force error and pointwise MAE (N) by row × skill × prompt, with the contributing counts."""
    rows = list(scores)
    columns = [(skill, band) for skill in scores[rows[0]] for band in scores[rows[0]][skill]]
    fig, axes = plt.subplots(1, 2, figsize=(1.1 * len(columns) + 3, 0.5 * len(rows) + 2.5))
    for ax, (key, title) in zip(axes, (("mean_force_error_n", "episode mean-force error (N)"),
                                       ("mae_n", "pointwise MAE (N)")), strict=True):
        values = np.full((len(rows), len(columns)), np.nan)
        counts = np.zeros_like(values, dtype=int)
        for i, row in enumerate(rows):
            for j, (skill, band) in enumerate(columns):
                errors = tracking_errors(scores[row][skill][band])
                counts[i, j] = errors.episodes
                if getattr(errors, key) is not None:
                    values[i, j] = getattr(errors, key)
        image = ax.imshow(values, cmap="viridis")
        for i in range(len(rows)):
            for j in range(len(columns)):
                label = "—" if np.isnan(values[i, j]) else f"{values[i, j]:.1f}"
                ax.text(j, i, f"{label}\nn={counts[i, j]}", ha="center", va="center", fontsize=7, color="w")
        ax.set_xticks(range(len(columns)), [f"{s[:5]}\n{b}" for s, b in columns], fontsize=7)
        ax.set_yticks(range(len(rows)), rows)
        ax.set_title(title)
        fig.colorbar(image, ax=ax, shrink=0.7)
    fig.tight_layout()
    fig.savefig(out, dpi=110)
    plt.close(fig)
    return out


def plot_failure_flow(scores: Scores, out: Path) -> Path:
    """Per row, how the episodes flow through the gates in order (task, then band, then mean force): a stacked bar
    of where each episode stops, the Sankey of the paper's failure breakdown in one axis."""
    rows = list(scores)
    stops = {row: failure_breakdown(scores, row) for row in rows}
    colors = {"task": "tab:red", "band": "tab:orange", "mean_force": "tab:olive", "joint": "tab:green"}
    labels = {"task": "fails the task gate", "band": "task, not the band", "mean_force": "task + band, not the mean "
              "force", "joint": "joint success"}
    fig, ax = plt.subplots(figsize=(7, 0.45 * len(rows) + 1.5))
    left = np.zeros(len(rows))
    for gate in ("joint", "mean_force", "band", "task"):
        counts = np.array([stops[row][gate] for row in rows], dtype=float)
        ax.barh(rows, counts, left=left, color=colors[gate], label=labels[gate])
        for i, c in enumerate(counts):
            if c:
                ax.text(left[i] + c / 2, i, f"{int(c)}", ha="center", va="center", fontsize=8, color="w")
        left += counts
    ax.invert_yaxis()
    ax.set(xlabel="episodes", title="where each episode stops (first unmet gate)")
    ax.legend(fontsize=7, loc="center left", bbox_to_anchor=(1.01, 0.5))  # inside, it hid the longest rows' counts
    fig.savefig(out, dpi=110, bbox_inches="tight")
    plt.close(fig)
    return out


def _episode_grid(files: dict[str, dict[str, Path]], start_s: float, ylabel: str, title: str, out: Path,
                  draw: Callable[[plt.Axes, str, Path], None]) -> Path:
    """One panel per skill (rows) and prompt (columns), each drawn from that episode's MCAP log by ``draw``, with
    the start of VLA control marked."""
    skills = list(files)
    bands = list(next(iter(files.values())))
    fig, axes = plt.subplots(len(skills), len(bands), figsize=(3.6 * len(bands), 2.4 * len(skills)), squeeze=False)
    for i, skill in enumerate(skills):
        for j, band in enumerate(bands):
            ax = axes[i][j]
            draw(ax, skill, files[skill][band])
            ax.axvline(start_s, color="k", lw=0.6, alpha=0.5)
            ax.set_title(f"{get_skill(skill).title}, {band}", fontsize=9)
            ax.set(xlabel="t (s)" if i == len(skills) - 1 else None, ylabel=ylabel if j == 0 else None)
            if j == 0:
                ax.legend(fontsize=6, ncol=2)
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    fig.savefig(out, dpi=100)
    plt.close(fig)
    return out


def _side(hand: int) -> str:
    return "left" if hand == 0 else "right"


def plot_tracking_diagnostics(files: dict[str, dict[str, Path]], row: str, start_s: float, out: Path) -> Path:
    """One episode per skill and prompt: the issued vs the measured palm force of the evaluated hands over time."""
    def draw(ax: plt.Axes, skill: str, path: Path) -> None:
        t_s, measured, issued, _ = palm_force_series(path)
        for hand in evaluated_hands(skill):
            ax.plot(t_s, issued[:, hand], lw=1.0, ls="--", label=f"issued ({_side(hand)})")
            ax.plot(t_s, measured[:, hand], lw=0.8, label=f"measured ({_side(hand)})")

    return _episode_grid(files, start_s, "palm force (N)",
                         f"{row}: issued vs measured force (scene 0; VLA control from the vertical line)", out, draw)


def plot_palm_errors(files: dict[str, dict[str, Path]], row: str, start_s: float, out: Path) -> Path:
    """The same episodes as :func:`plot_tracking_diagnostics`: the evaluated palms' tracking error (measured minus
    issued target) per axis of the base-relative reset-heading frame."""
    def draw(ax: plt.Axes, skill: str, path: Path) -> None:
        t_s, error = palm_error_series(path)
        for hand in evaluated_hands(skill):
            for axis, name in enumerate("xyz"):
                ax.plot(t_s, 100 * error[:, hand, axis], lw=0.8, ls="-" if hand == 1 else "--",
                        label=f"{_side(hand)} {name}")

    return _episode_grid(files, start_s, "palm error (cm)",
                         f"{row}: palm tracking error in the reset-heading frame (x forward, y left, z up)", out, draw)
