"""The periodic orthorhombic cell under imposed macroscopic strain.

The cell has lengths box = box0 (1 + eps) (engineering strains eps_xx, eps_yy, eps_zz, no shear).
A strain increment moves every particle affinely (x_a <- x_a (1 + eps_a')/(1 + eps_a)) before the
forces are computed (Sec. 2.3); branch vectors are minimum images in the deformed cell.
"""

from __future__ import annotations

import math

import numba
import numpy as np

import engine._numba_env  # noqa: F401
from engine.config import ERROR_MODEL, FASTMATH


@numba.njit(cache=True, fastmath=FASTMATH, error_model=ERROR_MODEL, inline="always")
def min_image_1d(d: float, b: float) -> float:
    """Minimum image of one separation component d [m] in a period b [m]: the only rounding rule."""
    return d - b * math.floor(d / b + 0.5)


@numba.njit(cache=True, fastmath=FASTMATH, error_model=ERROR_MODEL, inline="always")
def min_image(dx: float, dy: float, dz: float, bx: float, by: float, bz: float) -> tuple[float, float, float]:
    """Minimum image of a separation in the orthorhombic cell of lengths (bx, by, bz) [m]."""
    return min_image_1d(dx, bx), min_image_1d(dy, by), min_image_1d(dz, bz)


@numba.njit(cache=True, fastmath=FASTMATH, error_model=ERROR_MODEL, inline="always")
def min_image_inv(dx, dy, dz, bx, by, bz, ix, iy, iz):
    """`min_image` with the inverse lengths (ix, iy, iz) [1/m] given (no division; the hot kernel)."""
    return (dx - bx * math.floor(dx * ix + 0.5), dy - by * math.floor(dy * iy + 0.5),
            dz - bz * math.floor(dz * iz + 0.5))


def min_image_np(d: np.ndarray, box: np.ndarray) -> np.ndarray:
    """Minimum image of separations d (..., 3) [m] (NumPy reference)."""
    return d - box * np.floor(d / box + 0.5)


def wrap(position: np.ndarray, box: np.ndarray) -> np.ndarray:
    """Positions wrapped into [0, box) [m]."""
    p = position - box * np.floor(position / box)
    return np.where(p >= box, p - box, p)


def branch_vectors(position: np.ndarray, pairs: np.ndarray, box: np.ndarray) -> np.ndarray:
    """(nb, 3) [m] minimum-image branch vectors x_j - x_i."""
    return min_image_np(position[pairs[:, 1]] - position[pairs[:, 0]], box)
