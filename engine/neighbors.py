"""Cell-list search of contact candidates between particles that were never bonded.

A candidate is a pair closer than R_i + R_j + skin (minimum image). The list is a Verlet list: the
driver rebuilds it only when the largest displacement since the last build (affine part included)
could have brought a new pair into contact.
"""

from __future__ import annotations

import math

import numba
import numpy as np

import engine._numba_env  # noqa: F401
from engine.cell import min_image


@numba.njit(cache=True)
def _search(x, r, box, skin, bonded_keys):
    n = x.shape[0]
    rmax = r.max()
    cut = 2.0 * rmax + skin
    ncell = np.empty(3, np.int64)
    for a in range(3):
        ncell[a] = max(1, int(math.floor(box[a] / cut)))
    cap = 8 * n + 16
    out = np.empty((cap, 2), np.int64)
    m = 0
    nn = np.int64(n)
    # an axis with fewer than 3 cells (a thin periodic cell: 3-4 particle layers through z) is one
    # cell wide and searched with offset 0 only; the minimum image still finds the nearest copy
    reach = np.empty(3, np.int64)
    for a in range(3):
        if ncell[a] < 3:
            ncell[a] = 1
            reach[a] = 0
        else:
            reach[a] = 1
    cell = np.empty(n, np.int64)
    for p in range(n):
        c = 0
        for a in range(3):
            k = int(math.floor(x[p, a] / box[a] * ncell[a]))
            if k < 0:
                k = 0
            if k >= ncell[a]:
                k = ncell[a] - 1
            c = c * ncell[a] + k
        cell[p] = c
    nc = ncell[0] * ncell[1] * ncell[2]
    order = np.argsort(cell, kind="mergesort")
    start = np.zeros(nc + 1, np.int64)
    for p in range(n):
        start[cell[p] + 1] += 1
    for c in range(nc):
        start[c + 1] += start[c]
    for i in range(n):
        ci = cell[i]
        cz = ci % ncell[2]
        cy = (ci // ncell[2]) % ncell[1]
        cx = ci // (ncell[1] * ncell[2])
        for ox in range(-reach[0], reach[0] + 1):
            for oy in range(-reach[1], reach[1] + 1):
                for oz in range(-reach[2], reach[2] + 1):
                    c = (((cx + ox) % ncell[0]) * ncell[1] + (cy + oy) % ncell[1]) * ncell[2] + (cz + oz) % ncell[2]
                    for e in range(start[c], start[c + 1]):
                        j = order[e]
                        if j <= i:
                            continue
                        dx, dy, dz = min_image(x[j, 0] - x[i, 0], x[j, 1] - x[i, 1], x[j, 2] - x[i, 2],
                                               box[0], box[1], box[2])
                        rc = r[i] + r[j] + skin
                        if dx * dx + dy * dy + dz * dz < rc * rc:
                            key = i * nn + j
                            k = np.searchsorted(bonded_keys, key)
                            if k < len(bonded_keys) and bonded_keys[k] == key:
                                continue
                            if m == cap:
                                new = np.empty((2 * cap, 2), np.int64)
                                new[:m] = out[:m]
                                out = new
                                cap *= 2
                            out[m, 0] = i
                            out[m, 1] = j
                            m += 1
    res = out[:m].copy()
    # fixed order (sorted by key) so the contact list does not depend on the cell traversal
    keys = res[:, 0] * nn + res[:, 1]
    idx = np.argsort(keys, kind="mergesort")
    return res[idx].copy()


def pair_keys(pairs: np.ndarray, n: int) -> np.ndarray:
    """Sorted int64 keys i n + j (i < j) of pairs (m, 2)."""
    p = np.sort(np.asarray(pairs, dtype=np.int64), axis=1)
    return np.sort(p[:, 0] * np.int64(n) + p[:, 1])


def contact_candidates(position: np.ndarray, radius: np.ndarray, box: np.ndarray, skin: float,
                       bonded_keys: np.ndarray) -> np.ndarray:
    """(m, 2) int64 pairs i < j, never bonded, with |l_ij| < R_i + R_j + skin [m], sorted by key."""
    return _search(np.ascontiguousarray(position, dtype=float), np.ascontiguousarray(radius, dtype=float),
                   np.ascontiguousarray(box, dtype=float), float(skin), bonded_keys)
