"""Compiled kernels of the packing generator (Sec. 2.4); the driver is `engine.packing`.

Reduced units inside: mean radius 1, Hertz modulus E* = 1, particle mass density 1 (mass
4/3 π r³). Orthorhombic periodic box, minimum image (valid while every side exceeds twice the
largest interaction distance, which the driver checks). Neighbour search by a cell list rebuilt with
a counting sort (deterministic order); every force loop runs over particle i and writes only i's
entries, so results do not depend on the number of threads.
"""

from __future__ import annotations

import math

import engine._numba_env  # noqa: F401  (sets NUMBA_CACHE_DIR before numba is imported)

# isort: split
import numpy as np
from numba import njit

from engine.cell import min_image_1d


@njit(cache=True)
def cell_grid(box, cell_min):
    """Cells per side (≥ 1) with side ≥ cell_min, and their lengths."""
    nc = np.empty(3, dtype=np.int64)
    cs = np.empty(3, dtype=np.float64)
    for d in range(3):
        nc[d] = max(1, int(math.floor(box[d] / cell_min)))
        cs[d] = box[d] / nc[d]
    return nc, cs


@njit(cache=True)
def build_cells(pos, box, nc):
    """Counting sort of particles by cell: (cell_of (n,), start (ncell + 1,), order (n,))."""
    n = pos.shape[0]
    ncell = nc[0] * nc[1] * nc[2]
    cell_of = np.empty(n, dtype=np.int64)
    count = np.zeros(ncell + 1, dtype=np.int64)
    for i in range(n):
        c = 0
        for d in range(3):
            k = int(math.floor(pos[i, d] / box[d] * nc[d]))
            if k < 0:
                k += nc[d]
            if k >= nc[d]:
                k -= nc[d]
            k = min(max(k, 0), nc[d] - 1)
            c = c * nc[d] + k
        cell_of[i] = c
        count[c + 1] += 1
    for c in range(ncell):
        count[c + 1] += count[c]
    fill = count[:-1].copy()
    order = np.empty(n, dtype=np.int64)
    for i in range(n):
        c = cell_of[i]
        order[fill[c]] = i
        fill[c] += 1
    return cell_of, count, order


@njit(cache=True)
def _offsets(ncd):
    """Distinct neighbour-cell offsets along one axis with ncd cells."""
    if ncd >= 3:
        return np.array([-1, 0, 1], dtype=np.int64)
    if ncd == 2:
        return np.array([0, 1], dtype=np.int64)
    return np.array([0], dtype=np.int64)


@njit(cache=True)
def wrap(pos, box):
    """Wrap positions into [0, box) in place."""
    n = pos.shape[0]
    for i in range(n):
        for d in range(3):
            x = pos[i, d] - box[d] * math.floor(pos[i, d] / box[d])
            if x >= box[d]:
                x -= box[d]
            pos[i, d] = x


@njit(cache=True)
def random_gas(radius, box, seed, max_trials):
    """Random sequential addition of non-overlapping spheres in the periodic box.

    Returns (pos (n, 3), ok). ok is False when some particle found no free spot in max_trials tries.
    """
    np.random.seed(seed)  # noqa: NPY002  (numba's per-thread legacy stream: seeded, deterministic)
    n = radius.shape[0]
    rmax = radius.max()
    nc, cs = cell_grid(box, 2.0 * rmax)
    ncell = nc[0] * nc[1] * nc[2]
    head = -np.ones(ncell, dtype=np.int64)
    nxt = -np.ones(n, dtype=np.int64)
    pos = np.zeros((n, 3))
    ox, oy, oz = _offsets(nc[0]), _offsets(nc[1]), _offsets(nc[2])
    p = np.empty(3)
    ci = np.empty(3, dtype=np.int64)
    for i in range(n):
        placed = False
        for _trial in range(max_trials):
            for d in range(3):
                p[d] = np.random.random() * box[d]  # noqa: NPY002
                ci[d] = min(int(p[d] / cs[d]), nc[d] - 1)
            free = True
            for a in ox:
                if not free:
                    break
                for b in oy:
                    if not free:
                        break
                    for c in oz:
                        cx = (ci[0] + a) % nc[0]
                        cy = (ci[1] + b) % nc[1]
                        cz = (ci[2] + c) % nc[2]
                        j = head[(cx * nc[1] + cy) * nc[2] + cz]
                        while j >= 0:
                            r2 = 0.0
                            for d in range(3):
                                dx = pos[j, d] - p[d]
                                dx = min_image_1d(dx, box[d])
                                r2 += dx * dx
                            s = radius[i] + radius[j]
                            if r2 < s * s:
                                free = False
                                break
                            j = nxt[j]
                        if not free:
                            break
            if free:
                for d in range(3):
                    pos[i, d] = p[d]
                cell = (ci[0] * nc[1] + ci[1]) * nc[2] + ci[2]
                nxt[i] = head[cell]
                head[cell] = i
                placed = True
                break
        if not placed:
            return pos, False
    return pos, True


@njit(cache=True)
def neighbour_pairs(pos, radius, box, skin):
    """Half Verlet list: pairs i < j with |l_ij| < R_i + R_j + skin (minimum image)."""
    n = pos.shape[0]
    nc, cs = cell_grid(box, 2.0 * radius.max() + skin)
    cell_of, start, order = build_cells(pos, box, nc)
    ox, oy, oz = _offsets(nc[0]), _offsets(nc[1]), _offsets(nc[2])
    cap = 16 * n
    pairs = np.empty((cap, 2), dtype=np.int64)
    m = 0
    for i in range(n):
        c = cell_of[i]
        cz0 = c % nc[2]
        cy0 = (c // nc[2]) % nc[1]
        cx0 = c // (nc[1] * nc[2])
        for a in ox:
            cx = (cx0 + a) % nc[0]
            for b in oy:
                cy = (cy0 + b) % nc[1]
                for cc in oz:
                    cz = (cz0 + cc) % nc[2]
                    cell = (cx * nc[1] + cy) * nc[2] + cz
                    for q in range(start[cell], start[cell + 1]):
                        j = order[q]
                        if j <= i:
                            continue
                        r2 = 0.0
                        for d in range(3):
                            dx = pos[j, d] - pos[i, d]
                            dx = min_image_1d(dx, box[d])
                            r2 += dx * dx
                        s = radius[i] + radius[j] + skin
                        if r2 < s * s:
                            if m == cap:
                                grown = np.empty((2 * cap, 2), dtype=np.int64)
                                grown[:cap] = pairs
                                pairs = grown
                                cap *= 2
                            pairs[m, 0] = i
                            pairs[m, 1] = j
                            m += 1
    return pairs[:m].copy()


@njit(cache=True)
def hertz_pair_forces(pos, radius, box, pairs, force):
    """Frictionless Hertz forces over a half pair list, F = 4/3 E* √R* δ^{3/2} (E* = 1).

    Serial and in list order (deterministic). Returns (2 × contacts, max overlap δ/R_i).
    """
    force[:, :] = 0.0
    z = 0
    omax = 0.0
    for p in range(pairs.shape[0]):
        i = pairs[p, 0]
        j = pairs[p, 1]
        dx = pos[i, 0] - pos[j, 0]
        dy = pos[i, 1] - pos[j, 1]
        dz = pos[i, 2] - pos[j, 2]
        dx = min_image_1d(dx, box[0])
        dy = min_image_1d(dy, box[1])
        dz = min_image_1d(dz, box[2])
        r2 = dx * dx + dy * dy + dz * dz
        s = radius[i] + radius[j]
        if r2 < s * s:
            r = math.sqrt(r2)
            delta = s - r
            rstar = radius[i] * radius[j] / s
            f = (4.0 / 3.0) * math.sqrt(rstar) * delta * math.sqrt(delta) / r
            force[i, 0] += f * dx
            force[i, 1] += f * dy
            force[i, 2] += f * dz
            force[j, 0] -= f * dx
            force[j, 1] -= f * dy
            force[j, 2] -= f * dz
            z += 2
            o = delta / min(radius[i], radius[j])
            if o > omax:
                omax = o
    return z, omax


@njit(cache=True)
def compact(pos, vel, radius, box, d_target, strain_per_step, dt, damping, max_steps, relax_steps, skin):
    """Isostatic compaction of a frictionless Hertzian gas to relative density d_target.

    Each step: affine shrink of box and positions by (1 - strain_per_step) (the periodic walls
    move inwards), Hertz forces, damped symplectic Euler v <- (v + F/m dt)(1 - damping),
    x <- x + v dt. When the density reaches d_target the box is held and `relax_steps` damped steps
    follow. Neighbours from a half Verlet list with `skin`, rebuilt when twice the largest
    non-affine displacement plus the affine closing of the list range exceeds the skin.
    Returns (steps, density, Z (contacts per particle), max overlap/r, list rebuilds, ok).
    """
    n = pos.shape[0]
    vol_p = 0.0
    inv_m = np.empty(n)
    for i in range(n):
        mi = 4.0 / 3.0 * math.pi * radius[i] ** 3
        vol_p += mi
        inv_m[i] = 1.0 / mi
    force = np.zeros((n, 3))
    reach = 2.0 * radius.max() + skin
    wrap(pos, box)
    pairs = neighbour_pairs(pos, radius, box, skin)
    ref = pos.copy()
    scale_since = 1.0
    rebuilds = 1
    steps = 0
    held = -1
    z = 0
    omax = 0.0
    keep = 1.0 - damping
    while steps < max_steps:
        if held < 0:
            dens = vol_p / (box[0] * box[1] * box[2])
            s = 1.0 - strain_per_step
            if dens / (s * s * s) >= d_target:
                s = (dens / d_target) ** (1.0 / 3.0)
                held = 0
            for d in range(3):
                box[d] *= s
            for i in range(n):
                for d in range(3):
                    pos[i, d] *= s
                    ref[i, d] *= s
            scale_since *= s
        else:
            held += 1
            if held > relax_steps:
                break
        # non-affine displacement since the last list build (positions are not wrapped in between)
        dmax2 = 0.0
        for i in range(n):
            r2 = 0.0
            for d in range(3):
                dd = pos[i, d] - ref[i, d]
                r2 += dd * dd
            if r2 > dmax2:
                dmax2 = r2
        if 2.0 * math.sqrt(dmax2) + reach * (1.0 - scale_since) > skin:
            wrap(pos, box)
            pairs = neighbour_pairs(pos, radius, box, skin)
            ref[:, :] = pos
            scale_since = 1.0
            rebuilds += 1
        z, omax = hertz_pair_forces(pos, radius, box, pairs, force)
        for i in range(n):
            for d in range(3):
                vel[i, d] = (vel[i, d] + force[i, d] * inv_m[i] * dt) * keep
                pos[i, d] += vel[i, d] * dt
        steps += 1
    wrap(pos, box)
    pairs = neighbour_pairs(pos, radius, box, skin)
    z, omax = hertz_pair_forces(pos, radius, box, pairs, force)
    dens = vol_p / (box[0] * box[1] * box[2])
    return steps, dens, z / n, omax, rebuilds, held >= 0


@njit(cache=True)
def _count_or_fill_bonds(pos, radius, box, kappa, nc, start, order, cell_of, counts, offsets, pairs, fill):
    n = pos.shape[0]
    ox, oy, oz = _offsets(nc[0]), _offsets(nc[1]), _offsets(nc[2])
    for i in range(n):
        c = cell_of[i]
        cz0 = c % nc[2]
        cy0 = (c // nc[2]) % nc[1]
        cx0 = c // (nc[1] * nc[2])
        m = 0
        for a in ox:
            cx = (cx0 + a) % nc[0]
            for b in oy:
                cy = (cy0 + b) % nc[1]
                for cc in oz:
                    cz = (cz0 + cc) % nc[2]
                    cell = (cx * nc[1] + cy) * nc[2] + cz
                    for q in range(start[cell], start[cell + 1]):
                        j = order[q]
                        if j <= i:
                            continue
                        r2 = 0.0
                        for d in range(3):
                            dx = pos[j, d] - pos[i, d]
                            dx = min_image_1d(dx, box[d])
                            r2 += dx * dx
                        s = kappa * (radius[i] + radius[j])
                        if r2 <= s * s:
                            if fill:
                                pairs[offsets[i] + m, 0] = i
                                pairs[offsets[i] + m, 1] = j
                            m += 1
        counts[i] = m


@njit(cache=True)
def bond_pairs(pos, radius, box, kappa):
    """All pairs i < j with |l_ij| ≤ κ(R_i + R_j) (Eq 10), minimum image; sorted by (i, j)."""
    n = pos.shape[0]
    nc, cs = cell_grid(box, 2.0 * kappa * radius.max())
    cell_of, start, order = build_cells(pos, box, nc)
    counts = np.zeros(n, dtype=np.int64)
    offsets = np.zeros(n + 1, dtype=np.int64)
    pairs = np.zeros((0, 2), dtype=np.int64)
    _count_or_fill_bonds(pos, radius, box, kappa, nc, start, order, cell_of, counts, offsets, pairs, False)
    for i in range(n):
        offsets[i + 1] = offsets[i] + counts[i]
    pairs = np.zeros((offsets[n], 2), dtype=np.int64)
    _count_or_fill_bonds(pos, radius, box, kappa, nc, start, order, cell_of, counts, offsets, pairs, True)
    # sort each particle's partners (cell order is not index order)
    for i in range(n):
        a, b = offsets[i], offsets[i + 1]
        if b - a > 1:
            pairs[a:b, 1] = np.sort(pairs[a:b, 1])
    return pairs
