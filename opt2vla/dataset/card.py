"""The dataset card (the release's README.md) and its force plot, from the per-episode metadata."""

from __future__ import annotations

from collections import Counter
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

from opt2vla.dataset.gr00t_modality_config import ACTION_HORIZON, EMBODIMENT_TAG, modality_config_name  # noqa: E402
from opt2vla.dataset.gr00t_stats import STATS_PATH  # noqa: E402
from opt2vla.dataset.mcap_log import LOG_EPOCH_UTC  # noqa: E402
from opt2vla.dataset.mcap_metadata import GLOBAL_INDEX_KEY, SKILL_INDEX_KEY, TYPES_RECORD, VALUES_RECORD  # noqa: E402
from schemas.dataset import ANNOTATION_KEY, CAMERA_KEY, DATASET_FPS, EE_FRAME, FORCE_BANDS, ROBOT_TYPE  # noqa: E402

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


def _friction_line(episodes: list[dict]) -> str:
    """The wiping episodes' table friction, which each episode's metadata records (``table_friction``)."""
    mus = [e["table_friction"] for e in episodes if e.get("table_friction") is not None]
    if not mus:
        return ""
    return (f"\nWiping friction (hand pad on the tabletop, Coulomb mu, drawn per episode and recorded as "
            f"`table_friction` in `meta/episodes.jsonl`): {min(mus):.2f}-{max(mus):.2f} over {len(mus)} episodes.\n")


def dataset_card(name: str, repo_id: str, episodes: list[dict], features: dict, provenance: dict,
                 validation: dict, licence: str, quality: dict) -> str:
    """Markdown: contents, schema, counts per skill x band x mass, yield (success-gated recording), falls and force
    tracking, how to load and view, provenance, licence. ``quality``: ``opt2vla.dataset.quality.release_quality``."""
    frames = sum(e["frames"] for e in episodes)
    prompts = sorted({e["prompt"] for e in episodes})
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
    config_name = modality_config_name(ROBOT_TYPE)
    return f"""# {name}

Force-aware whole-body manipulation by a simulated Unitree G1 (MuJoCo): {len(episodes)} episodes, {frames} frames at
{DATASET_FPS} Hz, recorded by {recorded_by} tracking whole-body trajectory-optimization references under commanded
palm forces. Each episode's language prompt names its force band.

Formats: `lerobot/` (LeRobot v3.0), `gr00t/` (LeRobot v2.1 with `meta/modality.json`, for GR00T), `mcap/` (one
MCAP log per episode at 200 Hz for Foxglove), `meta/episodes.jsonl` (per-episode metadata), `provenance/` (the TO
reference libraries and controllers it came from).

## Frames

{_table(["key", "dtype", "shape", "names"], schema_rows)}

`action` is the command a VLA issues: the four end-effector targets (left palm, right palm, left foot, right foot)
in the {EE_FRAME} frame (the floating base: origin and axes of the `{EE_FRAME}` body; element names
`left_palm.x_in_{EE_FRAME}`, ...) and the two palm normal-force references (N). `observation.ee_pos` is in the same
frame; the MCAP `/command` topic gives the same targets in the world frame. The task string is the prompt; bands:
gentle 0-7 N, firm 7-14 N, strong 14-20 N. Prompts: {"; ".join(f'"{p}"' for p in prompts)}.

## Counts

{_table(["skill", "band", "box mass", "episodes"], count_rows)}
{_friction_line(episodes)}
Recording is success-gated: each planned episode is attempted (a new seed and another trajectory of its band each
time) until the skill's success test passes, at most a fixed number of times; only successful episodes are released.
Yield = released / attempts; falls over all attempts; force MAE over the released episodes.

{_table(["skill", "band", "episodes", "attempts", "yield", "falls", "force MAE (N)"], yield_rows)}

Planned episodes out of attempts (not released): {exhausted or "none"}.

![realized vs commanded force]({FORCE_PLOT})

Force MAE: mean |measured - commanded| palm force over the sustained-contact window (pickup: the final 2 s).

## Load it

`DIR` is the folder the release was pulled into (`opt2vla dataset pull {name} --to DIR`).

**LeRobot** (v3.0, offline):

```python
from lerobot.datasets.lerobot_dataset import LeRobotDataset
ds = LeRobotDataset("{repo_id}", root="DIR/lerobot")
frame = ds[0]; frame["{CAMERA_KEY}"], frame["observation.state"], frame["action"], frame["task"]
```

`lerobot-dataset-viz --repo-id {repo_id} --root DIR/lerobot --episode-index 0` shows an episode in Rerun.

**GR00T** (N1.6 and later): `DIR/gr00t` is LeRobot v2.1 with `meta/modality.json`, GR00T's normalization
statistics `{STATS_PATH}` (mean, std, min, max, q01, q99 of every float column, computed from the exported frames;
GR00T slices them per sub-key) and the modality configuration `{config_name}` (embodiment `{EMBODIMENT_TAG}`:
video `chest`, state sub-keys joint_pos, joint_vel, base_ang_vel, projected_gravity, arm_torque, action sub-keys
ee_target and force_ref as absolute values over a {ACTION_HORIZON}-step horizon, language `{ANNOTATION_KEY}`).
From an Isaac-GR00T checkout:

```bash
python gr00t/experiment/launch_finetune.py --base-model-path nvidia/GR00T-N1.7-3B --dataset-path DIR/gr00t \\
    --embodiment-tag {EMBODIMENT_TAG} --modality-config-path DIR/gr00t/{config_name} --num-gpus 1 \\
    --output-dir runs/{name}
```

`gr00t/data/stats.py` finds the shipped statistics valid and leaves the folder unchanged (it can be read-only). The
export was checked by converting it back with LeRobot's own v2.1 to v3.0 converter: {validation.get("frames")} frames
compared, max state difference {validation.get("max_state_abs_diff")}, max video difference
{validation.get("max_video_mean_abs_diff")} (mean abs, 0-255).

**Foxglove**: open `DIR/mcap/episode_NNNNNN.mcap` (one per episode, 200 Hz; desktop app *Open local file*, or drop it
on app.foxglove.dev). Topics: `/joint_states`, `/command` (end-effector targets in the `world` frame, palm force
references), `/palm_force` (measured vs reference), `/contact_force` (each palm's force vector, world frame),
`/wrist_wrench` (each wrist's F/T sensor, hand frame), `/camera/chest` (`foxglove.CompressedVideo`, H.264, 50 Hz), `/tf`
at 50 Hz
(`foxglove.FrameTransforms`: every robot body, the targets and measured end effectors under `world`, and the camera's
optical frame `chest_camera_optical` under `torso_link`: +z along the view, +x right and +y down in the image),
`/targets` (`foxglove.SceneUpdate`). Every `frame_id` is a frame on `/tf`. Log times start at {LOG_EPOCH_UTC} (a fixed
epoch, not the wall clock) plus the time into the episode. Metadata record `{VALUES_RECORD}` holds the episode's row of
`meta/episodes.jsonl` (`{GLOBAL_INDEX_KEY}` in this release, `{SKILL_INDEX_KEY}` among its skill's episodes; strings as
they are, other values as JSON), record `{TYPES_RECORD}` the JSON type of each key. To list them without Foxglove:

```bash
python -c "from mcap.reader import make_reader; r = make_reader(open('DIR/mcap/episode_000000.mcap', 'rb')); \\
print(sorted(c.topic for c in r.get_summary().channels.values()), [m.metadata for m in r.iter_metadata()])"
```

## Provenance

Code version `{provenance["code_version"]}`, preset `{provenance["preset"]}`, seed {provenance["seed"]}.

{upstream}

## Licence

The robot model is the Unitree G1 of MuJoCo Menagerie, distributed under this licence:

```
{licence.strip()}
```
"""
