"""TO solve-time benchmark: every case of a preset's grid, solved in one process on one core."""

from __future__ import annotations

import os

import numpy as np
from rich.console import Console
from rich.progress import track

from opt2vla.trajopt.library import case_groups, solve_group, summary_stats, tables
from schemas.presets import get_preset


def bench_to(preset: str = "local", skills: tuple[str, ...] | None = None) -> dict:
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    configs = get_preset(preset).to_generation
    work = [(group, config.solver) for skill, config in configs.items() if skills is None or skill in skills
            for group in case_groups(config)]
    results = []
    for group, solver in track(work, description=f"solving the {preset} grid", console=Console(stderr=True)):
        results.extend(solve_group(group, solver))
    _, stats = tables(results)
    summary = summary_stats(stats)
    cold = [t.solve_s for group_start, (_, t) in zip(_group_starts(results), results, strict=True) if group_start]
    return {
        "preset": preset,
        "trajectories": summary["trajectories"],
        "median_solve_s": summary["median_solve_s"],
        "p95_solve_s": summary["p95_solve_s"],
        "converged_valid_fraction": summary["converged_valid_fraction"],
        "median_cold_solve_s": float(np.median(cold)) if cold else 0.0,
        "median_iterations": float(np.median([t.iterations for _, t in results])),
        "max_hand_force_error_n": summary["max_hand_force_error_n"],
    }


def _group_starts(results: list) -> list[bool]:
    """True for the first case of each group (solved without a warm start)."""
    starts, previous = [], None
    for case, _ in results:
        key = (case.skill, case.scene_json, case.stroke_angle_deg)
        starts.append(key != previous)
        previous = key
    return starts
