"""Coulomb drag of a face sliding on a surface, as the trajectory optimization plans it and the teacher corrects it."""

from __future__ import annotations

import numpy as np

SLIP_SPEED_SMOOTHING_M_S = 0.01
"""The drag is ``-mu f_n v / sqrt(|v|^2 + eps^2)``: the sign of the slip velocity smoothed over this speed, so it turns
through zero at a stroke's reversal (95 % of ``mu f_n`` from 3 eps, 3 cm/s) instead of jumping."""


def coulomb_drag(mu: float, normal_force_n: float, velocity: np.ndarray, normal: np.ndarray) -> np.ndarray:
    """The surface's tangential force on a face pressed with ``normal_force_n`` and moving at ``velocity`` (world,
    3-vectors; ``normal`` the unit surface normal): ``mu f_n`` against the velocity's tangential part."""
    normal = np.asarray(normal, dtype=float)
    slip = np.asarray(velocity, dtype=float) - (np.asarray(velocity) @ normal) * normal
    return -mu * normal_force_n * slip / np.sqrt(slip @ slip + SLIP_SPEED_SMOOTHING_M_S**2)
