"""Table I and the force figures from per-episode records."""

import json

from opt2vla.evaluation.report import force_tracking_table, plot_force_distributions, plot_pickup_fits, table_markdown


def _episode(target: float, measured: float, mass: float = 1.0, fell: bool = False) -> dict:
    error = abs(measured - target)
    return {"target_force_n": target, "measured_mean_n": measured, "mae_n": error, "mean_sq_error_n2": error**2,
            "samples": 10, "fell": fell, "success": not fell and mass < 1.0, "scene": {"box_mass_kg": mass}}


def _results() -> dict:
    """FCT realizes 90 % of every target, MO 8 N whatever the command; 3 N is outside the table's levels."""
    levels = (3.0, 5.0, 10.0, 15.0, 20.0)
    return {"box_pickup": {
        "MO": {"records": [_episode(f, 8.0, m) for f in levels for m in (0.5, 1.0)]},
        "FCT": {"records": [_episode(f, 0.9 * f, m, fell=f == 20.0 and m == 1.0) for f in levels for m in (0.5, 1.0)]},
    }}


def test_table_has_the_issue_shape_and_pools_the_four_levels():
    table = force_tracking_table(_results())
    fct = table["box_pickup"]["FCT"]
    assert set(fct) == {"5", "10", "15", "20", "avg"}
    assert set(fct["avg"]) == {"mae_n", "std_n", "success_rate", "episodes", "fall_rate"}
    assert fct["10"]["mae_n"] == 1.0 and fct["10"]["episodes"] == 2 and fct["10"]["std_n"] == 0.0
    assert fct["avg"]["mae_n"] == (0.5 + 1.0 + 1.5 + 2.0) / 4 and fct["avg"]["episodes"] == 8  # 3 N left out
    assert fct["20"]["fall_rate"] == 0.5 and fct["avg"]["fall_rate"] == 1 / 8
    assert fct["10"]["success_rate"] == 0.5 and fct["avg"]["success_rate"] == 0.5  # the 0.5 kg box, no fall
    assert table["box_pickup"]["MO"]["5"]["mae_n"] == 3.0
    json.dumps(table)


def test_markdown_and_figures(tmp_path):
    table = force_tracking_table(_results())
    md = table_markdown(table)
    assert "| Box pickup | FCT | 0.5 ± 0.0 | 1.0 ± 0.0 | 1.5 ± 0.0 | 2.0 ± 0.0 | 1.2 ± 0.6 | 50 % | 12 % | 0.9 |" in md
    assert plot_force_distributions(_results(), tmp_path / "d.png").stat().st_size > 10_000
    assert plot_pickup_fits(_results()["box_pickup"], tmp_path / "f.png").stat().st_size > 10_000
