"""Controller variants of the paper: motion-only, force-conditioned, force-conditioned with TO torque supervision."""

from __future__ import annotations

from enum import StrEnum


class Variant(StrEnum):
    MO = "MO"
    FC = "FC"
    FCT = "FCT"
