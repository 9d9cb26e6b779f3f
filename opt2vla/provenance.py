"""Stage versions for artifact digests: an artifact stays valid while what its stage computes is unchanged, however
the code that computes it is laid out.

A stage's digest covers its version (``STAGE_VERSIONS``), its config and its upstream digests, not the source files
it runs: moving a function between modules, renaming a helper or rewording a docstring keeps every artifact (and
the committed controllers and planners) valid. A change of what a stage computes bumps its version. The behaviour
probes in ``tests/test_stage_versions.py`` run each stage's code on a small fixed input and compare the outputs
with the ones recorded for its version (``tests/stage_behaviour.json``): a changed output under an unchanged
version fails there, and says to bump.

The versions before a stage's first bump are the source hashes that keyed its artifacts until then
(``<release>+<12 hex>``), so switching to explicit versions retrained nothing. A bump writes ``<stage>-N`` with a
comment naming what changed.
"""

from __future__ import annotations

STAGE_VERSIONS: dict[str, str] = {
    "to_generation": "to_generation-2",  # 2: wiping plans Coulomb drag (a 3-D contact), 15 s back-and-forth wipes,
    # 20 s pickups, 15 s shelf pushes, forces as 3-vectors, the dynamics residual from the knots, rubber-on-cardboard
    # grips with a 20 % margin (was 0.1.0+713c08e644fc)
    "fct_training": "fct_training-2",  # 2: the wiping pad's friction 0.3-0.6 drawn per episode, a compliant pad,
    # the teacher's drag correction, no hand-hand contact, hand pads mu 1.0 (was 0.1.0+c37ae48631af)
    "rollouts": "rollouts-5",  # 2: episodes.json in LeRobot's (recording) order (was 0.1.0+d3e1e62158e6);
    # 3: palm force vectors and wrist wrenches in the frames and the log; 4: the MCAP camera as H.264; 5: the
    # episode's table friction in its metadata
    "release": "release-5",  # 2: the card lists force vectors, wrenches (was 0.1.0+1ad967657994); 3: MCAP topics;
    # 4: no training checkpoints in provenance/; 5: the card states the wiping friction
    "vla_features": "0.1.0+2858add554d7",
    "vla_training": "0.1.0+edc014947e15",
    "closed_loop": "closed_loop-4",  # 2: the logs' camera as H.264; 3: the appendix's resets, wipe scenes by direction;
    # 4: wiping friction drawn per episode, no hand-hand contact
}
"""Each artifact stage's version (and the closed-loop evaluation's, which keys its cached batches)."""


def stage_version(stage: str) -> str:
    """The version of ``stage``; raises ValueError naming the known stages for another name."""
    try:
        return STAGE_VERSIONS[stage]
    except KeyError:
        raise ValueError(f"unknown stage {stage!r} (known: {', '.join(STAGE_VERSIONS)})") from None
