"""Every stage as a Prefect deployment, served by one process; the factory rebuilds on a cron schedule."""

from __future__ import annotations

from prefect import serve

from flows.factory import factory
from flows.fct_training import fct_training
from flows.release import release
from flows.rollouts import rollouts
from flows.to_generation import to_generation
from flows.vla_evaluation import paper_comparison, vla_evaluation
from flows.vla_training import vla_training

DESCRIPTIONS = {
    to_generation: "Whole-body TO reference libraries per skill.",
    fct_training: "Force-conditioned controllers (MO / FC / FCT) per skill, distilled from the teacher.",
    rollouts: "Rollout shards recorded by the FCT controllers (camera, proprioception, forces, MCAP).",
    release: "The versioned dataset release: LeRobot v3.0, GR00T v2.1, MCAP, card.",
    vla_training: "The VLA planner variants (C0-C8) fine-tuned on a release (frozen features cached).",
    vla_evaluation: "Closed-loop VLA + FCT evaluation with the paper's protocol (Tables II-IV, oracles).",
    paper_comparison: "The paper's comparison on one release: every planner and seed trained where missing, then "
                      "every row scored (Tables II-IV with intervals and paired tests).",
}


def deployments(schedule: str | None, preset: str, store: str) -> list:
    """One deployment per flow, its form opening on ``preset`` and ``store`` (the other fields on their
    defaults); the factory's on the rebuild ``schedule``."""
    parameters = {"preset": preset, "store": store}
    return [factory.to_deployment(name="factory", cron=schedule, parameters=parameters,
                                  description="The whole chain, cached stage by stage; scheduled rebuilds."),
            *(stage.to_deployment(name=stage.name, parameters=parameters, description=description)
              for stage, description in DESCRIPTIONS.items())]


def serve_all(schedule: str | None, preset: str, store: str) -> None:
    serve(*deployments(schedule, preset, store))
