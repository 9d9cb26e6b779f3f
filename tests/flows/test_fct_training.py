"""The FCT-training stage through Prefect: trains on the library artifact, exports, and is cached."""

import json

import numpy as np
import pytest

from opt2vla import progress
from schemas.errors import ConfigError
from storage import list_artifacts, open_store, verify_artifact


class StepLines(progress.Listener):
    def __init__(self) -> None:
        self.lines: list[str] = []

    def step(self, line: str) -> None:
        self.lines.append(line)


def test_fct_training_trains_exports_and_caches(prefect_api, tmp_path):
    from flows.fct_training import fct_training
    from schemas.control import Variant

    store = str(tmp_path / "store")
    params = dict(preset="smoke", skills=["box_pickup"], variants=[Variant.MO], store=store)
    with progress.listening(StepLines()) as lines:
        first = fct_training(**params)
    # a training is announced with the hint that a committed controller is seeded, not trained again
    assert any("training it" in line and "make seed-store PRESET=smoke" in line for line in lines.lines)
    ref = first["box_pickup/MO"]
    (manifest,) = list_artifacts(open_store(store), "fct_training")
    assert {"checkpoint.pt", "policy.pt", "policy.onnx", "training_curves.png", "curves.json"} <= set(manifest["files"])
    to_digest = list_artifacts(open_store(store), "to_generation")[0]["digest"]
    assert manifest["upstream"] == {"to_generation": to_digest}
    assert verify_artifact(open_store(store), "fct_training", ref.digest) == []
    with progress.listening(StepLines()) as lines:
        again = fct_training(**params)
    assert again == first
    assert not any("training it" in line for line in lines.lines)
    # the ONNX export stands alone (weights embedded) and agrees with the TorchScript one
    import onnx
    import torch
    from onnx.reference import ReferenceEvaluator

    folder = tmp_path / "fetched"
    open_store(store).get_file(f"{ref.key_prefix}policy.onnx", folder / "policy.onnx")
    open_store(store).get_file(f"{ref.key_prefix}policy.pt", folder / "policy.pt")
    from opt2vla.control.observations import group_dims

    obs = np.random.default_rng(0).normal(size=(3, group_dims(Variant.MO)["policy"])).astype(np.float32)
    session = ReferenceEvaluator(onnx.load(str(folder / "policy.onnx")))
    onnx_action = session.run(None, {session.input_names[0]: obs})[0]
    torch_action = torch.jit.load(str(folder / "policy.pt"))(torch.from_numpy(obs)).detach().numpy()
    np.testing.assert_allclose(onnx_action, torch_action, atol=1e-4)
    # and the evaluation reads the stored controller: Table I, figures and provenance
    from tasks.force_evaluation import evaluate_preset

    with progress.listening(StepLines()) as lines:
        table = evaluate_preset("smoke", store, ["box_pickup"], [Variant.MO], tmp_path / "eval", command="test")
    assert [line.split(":")[0] for line in lines.lines] == ["box_pickup replay", "box_pickup teacher", "box_pickup MO"]
    # a controller that is not trained fails the evaluation before its first row, naming the command that trains it
    with progress.listening(StepLines()) as lines, pytest.raises(ConfigError, match=(
            "box_pickup FC controller .*opt2vla stage fct --skill box_pickup --variant FC --preset smoke")):
        evaluate_preset("smoke", store, ["box_pickup"], [Variant.MO, Variant.FC], tmp_path / "eval_fc")
    assert lines.lines == [] and not (tmp_path / "eval_fc").exists()
    row = table["box_pickup"]["MO"]
    assert row["5"]["episodes"] == 1 and row["15"]["episodes"] == 1 and row["10"]["episodes"] == 0
    assert row["avg"]["episodes"] == 2
    # the avg row pools the sustained-window samples of the evaluated episodes (the paper's MAE), as recorded
    records = json.loads((tmp_path / "eval" / "force_tracking_episodes.json").read_text())["box_pickup"]["MO"]
    scored = [r for r in records["records"] if r["target_force_n"] in (5.0, 15.0) and r["samples"]]
    assert scored and row["avg"]["mae_n"] == pytest.approx(
        sum(r["mae_n"] * r["samples"] for r in scored) / sum(r["samples"] for r in scored))
    assert row["avg"]["success_rate"] == np.mean([r["success"] for r in records["records"]
                                                  if r["target_force_n"] in (5.0, 15.0)])
    assert {p.name for p in (tmp_path / "eval").iterdir()} >= {"force_tracking.json", "force_tracking.md",
                                                              "force_distributions.png", "provenance.json"}
