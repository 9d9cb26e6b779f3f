"""Vectorized rigid-body geometry used by the success tests (quaternions are MuJoCo's w, x, y, z)."""

from __future__ import annotations

import itertools

import numpy as np

_CORNER_SIGNS = np.array(list(itertools.product((-1.0, 1.0), repeat=3)))


def quat_to_matrix(quat_wxyz: np.ndarray) -> np.ndarray:
    """Rotation matrices (..., 3, 3) of unit quaternions (..., 4)."""
    q = quat_wxyz / np.linalg.norm(quat_wxyz, axis=-1, keepdims=True)
    w, x, y, z = np.moveaxis(q, -1, 0)
    return np.stack(
        [
            np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)], -1),
            np.stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)], -1),
            np.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], -1),
        ],
        -2,
    )


def box_corners(pos: np.ndarray, quat_wxyz: np.ndarray, half_size: np.ndarray) -> np.ndarray:
    """World positions (..., 8, 3) of an oriented box's corners."""
    local = _CORNER_SIGNS * np.asarray(half_size)
    return pos[..., None, :] + np.einsum("...ij,kj->...ki", quat_to_matrix(quat_wxyz), local)


def quat_conjugate(q: np.ndarray) -> np.ndarray:
    return q * np.array([1.0, -1.0, -1.0, -1.0])


def quat_multiply(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton product of (..., 4) quaternions, w first."""
    aw, ax, ay, az = np.moveaxis(a, -1, 0)
    bw, bx, by, bz = np.moveaxis(b, -1, 0)
    return np.stack([aw * bw - ax * bx - ay * by - az * bz, aw * bx + ax * bw + ay * bz - az * by,
                     aw * by - ax * bz + ay * bw + az * bx, aw * bz + ax * by - ay * bx + az * bw], -1)


def orientation_error(reference_wxyz: np.ndarray, measured_wxyz: np.ndarray) -> np.ndarray:
    """Rotation vector (..., 3) of ``reference^-1 * measured``: zero when aligned, its norm the angle (rad)."""
    q = quat_multiply(quat_conjugate(reference_wxyz), measured_wxyz)
    q = q * np.sign(q[..., :1] + (q[..., :1] == 0))  # shortest rotation
    vec = q[..., 1:]
    norm = np.linalg.norm(vec, axis=-1, keepdims=True)
    angle = 2.0 * np.arctan2(norm, q[..., :1])
    return np.where(norm > 1e-12, vec / np.maximum(norm, 1e-12) * angle, 2.0 * vec)
