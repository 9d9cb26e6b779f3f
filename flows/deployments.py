"""Every stage as a Prefect deployment, served by one process; the factory rebuilds on a cron schedule."""

from __future__ import annotations

from prefect import serve

from flows.factory import FactoryParams, factory
from flows.fct_training import FctTrainingParams, fct_training
from flows.release import ReleaseParams, release
from flows.rollouts import RolloutParams, rollouts
from flows.to_generation import ToGenerationParams, to_generation
from flows.vla_evaluation import VlaEvaluationParams, vla_evaluation
from flows.vla_training import VlaTrainingParams, vla_training
from schemas.skills import SKILLS


def deployments(schedule: str | None, preset: str, store: str) -> list:
    return [
        factory.to_deployment(name="factory", cron=schedule,
                              parameters={"params": FactoryParams(preset=preset, store=store).model_dump()},
                              description="The whole chain, cached stage by stage; scheduled rebuilds."),
        to_generation.to_deployment(
            name="to_generation",
            parameters={"params": ToGenerationParams(preset=preset, skills=list(SKILLS), store=store).model_dump()},
            description="Whole-body TO reference libraries per skill."),
        fct_training.to_deployment(
            name="fct_training",
            parameters={"params": FctTrainingParams(preset=preset, store=store).model_dump(mode="json")},
            description="Force-conditioned controllers (MO / FC / FCT) per skill, distilled from the teacher."),
        rollouts.to_deployment(
            name="rollouts", parameters={"params": RolloutParams(preset=preset, store=store).model_dump()},
            description="Rollout shards recorded by the FCT controllers (camera, proprioception, forces, MCAP)."),
        release.to_deployment(
            name="release", parameters={"params": ReleaseParams(preset=preset, store=store).model_dump()},
            description="The versioned dataset release: LeRobot v3.0, GR00T v2.1, MCAP, card."),
        vla_training.to_deployment(
            name="vla_training", parameters={"params": VlaTrainingParams(preset=preset, store=store).model_dump()},
            description="The VLA planner variants (C0-C8) fine-tuned on a release (frozen features cached)."),
        vla_evaluation.to_deployment(
            name="vla_evaluation",
            parameters={"params": VlaEvaluationParams(preset=preset, store=store).model_dump()},
            description="Closed-loop VLA + FCT evaluation with the paper's protocol (Tables II-IV, oracles)."),
    ]


def serve_all(schedule: str | None, preset: str, store: str) -> None:
    serve(*deployments(schedule, preset, store))
