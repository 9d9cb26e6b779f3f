"""The served deployments and the work-pool recipe (`deploy/prefect.yaml`) describe the same stages, with the same
schedule and defaults."""

import importlib
from pathlib import Path

import yaml

from flows.deployments import deployments
from flows.params import DEFAULT_SCHEDULE

RECIPE = Path(__file__).parents[2] / "deploy" / "prefect.yaml"


def test_the_recipe_and_the_served_deployments_agree():
    recipe = {d["name"]: d for d in yaml.safe_load(RECIPE.read_text())["deployments"]}
    served = {d.name: d for d in deployments(DEFAULT_SCHEDULE, "local", ".factory/store")}
    assert recipe.keys() == served.keys()
    assert [s["cron"] for s in recipe["factory"]["schedules"]] == [DEFAULT_SCHEDULE]
    assert [s.schedule.cron for s in served["factory"].schedules] == [DEFAULT_SCHEDULE]
    for name, deployment in served.items():
        path, function = recipe[name]["entrypoint"].split(":")
        assert getattr(importlib.import_module(path.removesuffix(".py").replace("/", ".")), function).name == \
            deployment.flow_name
        assert deployment.parameters == recipe[name]["parameters"] == {"preset": "local", "store": ".factory/store"}
        fields = deployment._parameter_openapi_schema.properties  # the form the UI draws and the server enforces
        assert list(fields)[:2] == ["preset", "store"], name  # flat: one form field per parameter
        assert fields["preset"]["enum"] == ["smoke", "local", "bench", "paper"], name
        assert deployment.enforce_parameter_schema, name
