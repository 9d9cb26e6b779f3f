"""The dataset card (the release's README.md) and its force plot, from the per-episode metadata."""

from __future__ import annotations

from collections import Counter
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

from schemas.dataset import CAMERA_KEY, DATASET_FPS, FORCE_BANDS, PROMPTS  # noqa: E402

FORCE_PLOT = "card/force_by_band.png"


def plot_force_by_band(episodes: list[dict], out: Path) -> Path:
    """Per skill: the realized mean palm force of each episode against its commanded force, coloured by band."""
    skills = sorted({e["skill"] for e in episodes})
    fig, axes = plt.subplots(1, len(skills), figsize=(4.5 * len(skills), 3.8), squeeze=False)
    for ax, skill in zip(axes[0], skills, strict=True):
        for k, band in enumerate(FORCE_BANDS):
            rows = [e for e in episodes if e["skill"] == skill and e["band"] == band and e["measured_force_n"]
                    is not None]
            ax.scatter([e["target_force_n"] for e in rows], [e["measured_force_n"] for e in rows], s=18,
                       color=f"C{k}", label=band)
        ax.plot([0, 20], [0, 20], "k--", lw=1)
        ax.set(title=skill, xlabel="commanded force (N)", ylabel="realized mean palm force (N)")
        ax.legend(fontsize=8)
    fig.tight_layout()
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=100)
    plt.close(fig)
    return out


RECORDERS = {"FCT": "the force-conditioned FCT controllers",
             "teacher": ("the privileged feedback teacher (the TO reference with palm-position and contact-force "
                         "feedback; the controller the FCT students are distilled from)")}


def _percent(value: float | None) -> str:
    return "n/a" if value is None else f"{100 * value:.0f} %"


def _table(header: list[str], rows: list[list]) -> str:
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    return "\n".join(lines + ["| " + " | ".join(str(c) for c in row) + " |" for row in rows])


def dataset_card(name: str, repo_id: str, episodes: list[dict], features: dict, provenance: dict,
                 validation: dict, licence: str, quality: dict) -> str:
    """Markdown: contents, schema, counts per skill x band x mass, yield (success-gated recording), falls and force
    tracking, how to load and view, provenance, licence. ``quality``: ``opt2vla.dataset.quality.release_quality``."""
    frames = sum(e["frames"] for e in episodes)
    counts = Counter((e["skill"], e["band"], e["box_mass_kg"]) for e in episodes)
    count_rows = [[s, b, "-" if m is None else f"{m:g} kg", n] for (s, b, m), n in sorted(
        counts.items(), key=lambda kv: (kv[0][0], list(FORCE_BANDS).index(kv[0][1]), kv[0][2] or 0))]
    yield_rows = [[skill, band, q["episodes"], q["attempts"], _percent(q["yield"]), _percent(q["fall_rate"]),
                   "n/a" if q["force_mae_n"] is None else f"{q['force_mae_n']:.2f}"]
                  for skill, s in sorted(quality["skills"].items())
                  for band, q in [*s["bands"].items(), ("all", s)]]
    exhausted = {skill: s["exhausted_slots"] for skill, s in quality["skills"].items() if s["exhausted_slots"]}
    recorded_by = " and ".join(RECORDERS[r] for r in sorted({e.get("recorder", "FCT") for e in episodes}))
    schema_rows = [[f"`{k}`", v["dtype"], "x".join(map(str, v["shape"])),
                    ", ".join(v["names"][:4]) + (" ..." if len(v["names"]) > 4 else "")]
                   for k, v in features.items()]
    upstream = "\n".join(f"- `{k}`: `{v}`" for k, v in sorted(provenance["digests"].items()))
    return f"""# {name}

Force-aware whole-body manipulation by a simulated Unitree G1 (MuJoCo): {len(episodes)} episodes, {frames} frames at
{DATASET_FPS} Hz, recorded by {recorded_by} tracking whole-body trajectory-optimization references under commanded
palm forces. Each episode's language prompt names its force band.

Formats: `lerobot/` (LeRobot v3.0), `gr00t/` (LeRobot v2.1 with `meta/modality.json`, for GR00T), `mcap/` (one
MCAP log per episode at 200 Hz for Foxglove), `meta/episodes.jsonl` (per-episode metadata), `provenance/` (the TO
reference libraries and controllers it came from).

## Frames

{_table(["key", "dtype", "shape", "names"], schema_rows)}

`action` is the command a VLA issues: the four end-effector targets in the base frame (left palm, right palm, left
foot, right foot) and the two palm normal-force references. The task string is the prompt; bands: gentle 0-7 N,
firm 7-14 N, strong 14-20 N. Prompts: {"; ".join(f'"{p}"' for p in PROMPTS.values())}.

## Counts

{_table(["skill", "band", "box mass", "episodes"], count_rows)}

Recording is success-gated: each planned episode is attempted (a new seed and another trajectory of its band each
time) until the skill's success test passes, at most a fixed number of times; only successful episodes are released.
Yield = released / attempts; falls over all attempts; force MAE over the released episodes.

{_table(["skill", "band", "episodes", "attempts", "yield", "falls", "force MAE (N)"], yield_rows)}

Planned episodes out of attempts (not released): {exhausted or "none"}.

![realized vs commanded force]({FORCE_PLOT})

Force MAE: mean |measured - commanded| palm force over the sustained-contact window (pickup: the final 2 s).

## Load it

```python
from lerobot.datasets.lerobot_dataset import LeRobotDataset
ds = LeRobotDataset("{repo_id}", root="DIR/lerobot")   # offline, from the pulled folder
frame = ds[0]; frame["{CAMERA_KEY}"], frame["observation.state"], frame["action"], frame["task"]
```

GR00T: point its LeRobot loader at `DIR/gr00t` (v2.1); `meta/modality.json` slices `observation.state`
(joint_pos, joint_vel, base_ang_vel, projected_gravity, arm_torque) and `action` (ee_target, force_ref). The export
was checked by converting it back with LeRobot's own v2.1 to v3.0 converter: {validation.get("frames")} frames compared,
max state difference {validation.get("max_state_abs_diff")}, max video difference
{validation.get("max_video_mean_abs_diff")} (mean abs, 0-255).

Foxglove: open `DIR/mcap/<episode>.mcap`; topics `/joint_states`, `/command`, `/palm_force` (measured vs reference),
`/camera/chest` (`foxglove.CompressedImage`), `/tf` (`foxglove.FrameTransforms`: every robot body, targets and
measured end effectors), `/targets` (`foxglove.SceneUpdate`).

## Provenance

Code version `{provenance["code_version"]}`, preset `{provenance["preset"]}`, seed {provenance["seed"]}.

{upstream}

## Licence

The robot model is the Unitree G1 of MuJoCo Menagerie, distributed under this licence:

```
{licence.strip()}
```
"""
