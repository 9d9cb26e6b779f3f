"""How sure a closed-loop comparison is: a 95 % interval on every success rate and a paired test for every ordering
the paper claims.

Intervals are Wilson score intervals (``scipy.stats.binomtest``): right at 0 % and 100 % and for the 30-90 episodes
of a row, where the normal approximation is not. They treat episodes as independent; the three prompts of a scene
share its reset, so they are slightly narrow where a scene decides all three.

A planner trained at several seeds (rows ``C7``, ``C7@1``, …) is one row over all its seeds' episodes
(:func:`pool_seeds`): its rate is the mean over seeds and its interval counts every episode, so it does not include
the spread between seeds (``joint_std`` beside it does).

Orderings are tested on the episodes both rows ran (same skill, prompt and scene: the protocol gives every row the
same episode list, ``tasks/vla_evaluation.py``) with the exact McNemar test: under "no difference" the discordant
pairs split 50 : 50, a two-sided binomial test on them. Concordant pairs carry no information about the order.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass
from typing import TYPE_CHECKING

from scipy.stats import binomtest

if TYPE_CHECKING:
    from opt2vla.evaluation.protocol import EpisodeScore

CONFIDENCE = 0.95
PAPER_ORDERINGS: tuple[tuple[str, str, str], ...] = (
    ("C7", "C6", "the auxiliary future-torque loss (with the torque token)"),
    ("C6", "C4", "torque as a token rather than concatenated to the state"),
    ("C7", "C8", "a frozen backbone rather than a fine-tuned one"),
    ("C4", "C2", "a 10-step history rather than the current state"),
    ("C7", "C0", "the full planner against the torque-blind, history-free baseline"),
)
"""(better, worse, what the paper credits): the orderings of its Table II that a release is checked for."""


def wilson_interval(successes: int, episodes: int) -> tuple[float, float]:
    """The 95 % Wilson interval of ``successes`` / ``episodes``."""
    if episodes == 0:
        raise ValueError("an interval needs at least one episode")
    ci = binomtest(successes, episodes).proportion_ci(confidence_level=CONFIDENCE, method="wilson")
    return float(ci.low), float(ci.high)


@dataclass(frozen=True)
class PairedTest:
    """``better`` against ``worse`` on the episodes both ran: joint success rates, the discordant pairs (only
    ``better`` succeeded, only ``worse`` did) and the exact McNemar p-value (two-sided)."""

    better: str
    worse: str
    claim: str
    episodes: int
    better_joint: float
    worse_joint: float
    better_only: int
    worse_only: int
    p_value: float

    def sentence(self) -> str:
        """What the test supports, in words."""
        gap = f"{100 * self.better_joint:.1f} vs {100 * self.worse_joint:.1f} %"
        pairs = f"{self.better_only} : {self.worse_only} discordant, exact McNemar p = {self.p_value:.3g}"
        if self.p_value < 1 - CONFIDENCE and self.better_only > self.worse_only:
            verdict = "supported"
        elif self.p_value < 1 - CONFIDENCE:
            verdict = "reversed"
        else:
            verdict = "not supported (no significant difference)"
        return f"{self.better} > {self.worse} ({self.claim}): {verdict}; {gap}, {pairs}, {self.episodes} episodes"


def paired_test(better: str, worse: str, claim: str, a: Sequence[bool], b: Sequence[bool]) -> PairedTest:
    """The exact McNemar test of paired outcomes ``a`` (of ``better``) and ``b`` (of ``worse``)."""
    if len(a) != len(b) or not a:
        raise ValueError(f"{better} and {worse}: paired outcomes need the same, non-zero number of episodes")
    a_only = sum(x and not y for x, y in zip(a, b, strict=True))
    b_only = sum(y and not x for x, y in zip(a, b, strict=True))
    p = binomtest(a_only, a_only + b_only, 0.5).pvalue if a_only + b_only else 1.0
    return PairedTest(better, worse, claim, len(a), sum(a) / len(a), sum(b) / len(b), a_only, b_only, float(p))


Scores = dict[str, dict[str, dict[str, list["EpisodeScore"]]]]


SEED_MARK = "@"
"""A planner row trained with a further seed: ``C7@1`` (``VlaTrainingConfig.runs``); ``C7`` is its first seed."""


def pool_seeds(scores: Scores) -> tuple[Scores, dict[str, list[str]]]:
    """Each planner scored at several training seeds (``C7``, ``C7@1``, ``C7@2``) as one row ``C7`` over all their
    episodes, seed after seed (every seed scores the same episode list, so its rates are the means over the seeds, and
    a paired test against another pooled row pairs seed with seed; against a one-seed row, its first seed); the other
    rows as they are. Returns the pooled scores and, per pooled row, the rows it pools."""
    runs: dict[str, list[str]] = {}
    for row in scores:
        runs.setdefault(row.partition(SEED_MARK)[0], []).append(row)
    pooled: Scores = {}
    for base, members in runs.items():
        pooled[base] = {skill: {band: [s for m in members for s in scores[m][skill][band]] for band in by_band}
                        for skill, by_band in scores[members[0]].items()}
    return pooled, runs


def _paired_outcomes(scores: Scores, x: str, y: str, outcome: Callable[[EpisodeScore], bool]
                     ) -> tuple[list[bool], list[bool]]:
    """The outcomes of rows ``x`` and ``y`` on the (skill, prompt, scene) episodes both ran."""
    a, b = [], []
    for skill, by_band in scores[x].items():
        for band, episodes in by_band.items():
            other = scores[y].get(skill, {}).get(band, [])
            for mine, theirs in zip(episodes, other, strict=False):
                a.append(outcome(mine))
                b.append(outcome(theirs))
    return a, b


def ordering_tests(scores: Scores, orderings: Sequence[tuple[str, str, str]] = PAPER_ORDERINGS) -> list[PairedTest]:
    """The paired test of every ordering whose two rows were both scored, each planner's seeds pooled
    (:func:`pool_seeds`)."""
    pooled = pool_seeds(scores)[0]
    return [paired_test(x, y, claim, *_paired_outcomes(pooled, x, y, lambda s: s.joint))
            for x, y, claim in orderings if x in pooled and y in pooled]


def as_json(tests: Sequence[PairedTest]) -> list[dict]:
    return [asdict(t) | {"sentence": t.sentence()} for t in tests]
