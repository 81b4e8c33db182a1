"""Continuum reference of the brick-and-mortar cell: 2D plane-strain finite elements (Sec. 4.1).

The shear-lag models (Eqs 24-25) assume tablets in uniform tension, an interface in pure shear and
no axial load in the interface. Where those assumptions fail (thick interfaces, φ ≈ 0.5, stiffness
ratio near 1), the DEM should be compared with an elastic solution of the same cell, not with the
model. This module gives one: the cell of `engine.rve` (two tablet rows, two continuous interfaces,
one end gap of width g per tablet row) meshed with bilinear quadrilaterals on a tensor-product grid
whose lines fall on every layer and gap boundary, linear isotropic phases, plane strain (ε_zz = 0,
as the DEM cell with periodic z), periodic fluctuations under an imposed macroscopic strain.

`cell_moduli` returns C11, C21, C12, C22 [Pa] (the slopes of the axial and transverse tests of
Sec. 3.2) and E_x, E_y of Eqs 22-23. Pure NumPy/SciPy (no Numba): one sparse direct solve with
two right-hand sides; a 240 × 96 mesh solves in well under a second.

Units: SI (Pa, m); lengths may be given in any consistent unit (only ratios matter).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

VOID_STIFFNESS = 1.0e-9  # Young's modulus of the gap elements relative to the tablet (keeps K regular)


@dataclass(frozen=True)
class CellModuli:
    """Homogenized plane-strain moduli of the cell [Pa]."""

    C11: float
    C21: float
    C12: float
    C22: float
    E_x: float  # Eq 22
    E_y: float  # Eq 23
    elements: int


def plane_strain_D(E: float | np.ndarray, nu: float | np.ndarray) -> np.ndarray:
    """Plane-strain elasticity matrix [Pa] in Voigt order xx, yy, xy (engineering shear): (3, 3) for
    scalars, (m, 3, 3) for arrays of E and ν."""
    E, nu = np.asarray(E, float), np.asarray(nu, float)
    f = E / ((1.0 + nu) * (1.0 - 2.0 * nu))
    D = np.zeros(E.shape + (3, 3))
    D[..., 0, 0] = D[..., 1, 1] = f * (1.0 - nu)
    D[..., 0, 1] = D[..., 1, 0] = f * nu
    D[..., 2, 2] = f * (0.5 - nu)
    return D


def _grid(breaks: list[float], length: float, h: float) -> np.ndarray:
    """Node coordinates on [0, length] including every break, spacing at most h."""
    pts = sorted({0.0, length, *[b for b in breaks if 0.0 < b < length]})
    out = [0.0]
    for a, b in zip(pts[:-1], pts[1:], strict=True):
        m = max(1, int(np.ceil((b - a) / h - 1e-9)))
        out.extend(list(a + (b - a) * np.arange(1, m + 1) / m))
    return np.array(out)


def cell_geometry(aspect_ratio: float, overlap_ratio: float, tablet_fraction: float,
                  gap_width: float) -> dict[str, float]:
    """Lengths of the cell in units of the tablet thickness t (see `engine.rve`): L, H, t_i, gap
    centres x_A, x_B and the gap width g (in t)."""
    t = 1.0
    ti = t * (1.0 - tablet_fraction) / tablet_fraction
    L = aspect_ratio * t
    L0 = overlap_ratio * L
    xa = (L - L0) / 2.0
    return {"t": t, "t_i": ti, "L": L, "H": 2.0 * (t + ti), "x_A": xa, "x_B": (xa + L0) % L, "g": gap_width}


def cell_moduli(aspect_ratio: float, overlap_ratio: float, tablet_fraction: float, E_t: float, nu_t: float,
                E_i: float, nu_i: float, gap_width: float | None = 0.0, elements_per_t: int = 24,
                max_element_aspect: float = 4.0) -> CellModuli:
    """Plane-strain C11, C21, C12, C22 and E_x, E_y (Eqs 22-23) of the RVE cell by finite elements.

    gap_width: end-gap width in tablet thicknesses (0 gives a gap of one element column, the
    shear-lag idealisation of a cut of zero width; None: no gaps, the laminate). elements_per_t:
    elements through the tablet thickness (the interface gets at least 4). Elements are at most
    `max_element_aspect` times longer than tall.
    """
    import scipy.sparse as sp
    import scipy.sparse.linalg as spla

    g = cell_geometry(aspect_ratio, overlap_ratio, tablet_fraction, gap_width or 0.0)
    L, H, t, ti = g["L"], g["H"], g["t"], g["t_i"]
    hy = min(t / elements_per_t, ti / 4.0)
    hx = max_element_aspect * hy
    gw = gap_width if gap_width else min(hx, 0.02 * L)
    gaps = [] if gap_width is None else [(g["x_A"], 0.0, t), (g["x_B"], t + ti, 2.0 * t + ti)]
    xb = []
    for xc, _, _ in gaps:
        xb += [(xc - gw / 2) % L, (xc + gw / 2) % L]
    xs = _grid(xb, L, min(hx, gw / 2) if gap_width else hx)
    ys = _grid([t, t + ti, 2 * t + ti], H, hy)
    nx, ny = len(xs) - 1, len(ys) - 1
    # element centres and materials
    xc_e = 0.5 * (xs[:-1] + xs[1:])
    yc_e = 0.5 * (ys[:-1] + ys[1:])
    X, Y = np.meshgrid(xc_e, yc_e, indexing="xy")  # (ny, nx)
    interface = ((Y > t) & (Y < t + ti)) | (Y > 2 * t + ti)
    void = np.zeros_like(interface)
    for xc, y0, y1 in gaps:
        dx = (X - xc + L / 2) % L - L / 2
        void |= (np.abs(dx) < gw / 2) & (Y > y0) & (Y < y1)
    E = np.where(interface, E_i, E_t)
    nu = np.where(interface, nu_i, nu_t)
    E = np.where(void, VOID_STIFFNESS * E_t, E)
    # element stiffness by 2x2 Gauss, vectorised over elements
    hxe = np.broadcast_to(np.diff(xs)[None, :], (ny, nx)).ravel()
    hye = np.broadcast_to(np.diff(ys)[:, None], (ny, nx)).ravel()
    Ee, nue = E.ravel(), nu.ravel()
    ne = nx * ny
    D = plane_strain_D(Ee, nue)
    gp = np.array([-1.0, 1.0]) / np.sqrt(3.0)
    xi_n = np.array([-1.0, 1.0, 1.0, -1.0])
    eta_n = np.array([-1.0, -1.0, 1.0, 1.0])
    Ke = np.zeros((ne, 8, 8))
    Bsum = np.zeros((ne, 3, 8))  # ∫ B dA (for the mean stress)
    for xi in gp:
        for eta in gp:
            dN_dxi = 0.25 * xi_n * (1 + eta * eta_n)
            dN_deta = 0.25 * eta_n * (1 + xi * xi_n)
            dNx = dN_dxi[None, :] * (2.0 / hxe[:, None])
            dNy = dN_deta[None, :] * (2.0 / hye[:, None])
            B = np.zeros((ne, 3, 8))
            B[:, 0, 0::2] = dNx
            B[:, 1, 1::2] = dNy
            B[:, 2, 0::2] = dNy
            B[:, 2, 1::2] = dNx
            w = (hxe * hye / 4.0)[:, None, None]
            Ke += w * np.einsum("eki,ekl,elj->eij", B, D, B)
            Bsum += w * B
    # connectivity with periodic wrap: node (i, j) -> j*nx + i (i mod nx, j mod ny)
    I, J = np.meshgrid(np.arange(nx), np.arange(ny), indexing="xy")
    I, J = I.ravel(), J.ravel()
    corners_i = np.stack([I, I + 1, I + 1, I], axis=1)
    corners_j = np.stack([J, J, J + 1, J + 1], axis=1)
    nodes = (corners_j % ny) * nx + (corners_i % nx)
    dofs = np.stack([2 * nodes, 2 * nodes + 1], axis=2).reshape(ne, 8)
    xcorner = xs[corners_i]
    ycorner = ys[corners_j]
    ndof = 2 * nx * ny
    rows = np.repeat(dofs, 8, axis=1).ravel()
    cols = np.tile(dofs, (1, 8)).ravel()
    K = sp.csc_matrix((Ke.ravel(), (rows, cols)), shape=(ndof, ndof))
    keep = np.arange(2, ndof)  # fix node 0's fluctuation (rigid translation)
    Kr = K[keep][:, keep]
    lu = spla.splu(Kr.tocsc())
    area = L * H
    out = []
    for strain in (np.array([1.0, 0.0, 0.0]), np.array([0.0, 1.0, 0.0])):
        # affine displacement u = ε·x at the element corners (unwrapped coordinates)
        ua = np.zeros((ne, 8))
        ua[:, 0::2] = strain[0] * xcorner + 0.5 * strain[2] * ycorner
        ua[:, 1::2] = strain[1] * ycorner + 0.5 * strain[2] * xcorner
        fe = -np.einsum("eij,ej->ei", Ke, ua)
        rhs = np.bincount(dofs.ravel(), weights=fe.ravel(), minlength=ndof)
        w = np.zeros(ndof)
        w[keep] = lu.solve(rhs[keep])
        ue = ua + w[dofs]
        sig = np.einsum("eij,ejk,ek->i", D, Bsum, ue) / area
        out.append(sig)
    (c11, c21, _), (c12, c22, _) = out
    e_x = c11 - (c12 / c22) * c21  # Eq 22
    e_y = c22 - (c21 / c11) * c12  # Eq 23
    return CellModuli(float(c11), float(c21), float(c12), float(c22), float(e_x), float(e_y), ne)
