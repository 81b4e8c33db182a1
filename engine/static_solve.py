"""Direct static solve of the intact bond network: the small-strain effective stiffness C.

The explicit engine reaches the elastic response by time stepping to quasi-static equilibrium; this
module gets the same numbers with one sparse factorisation and no time stepping (issue 5: "a spec
that asks only for elastic moduli uses the static route").

Model (Radi et al. 2019, Sec. 2.1, Eqs 1, 3-6; PHYSICS.md "Bond law"): each intact bond i-j is a
linear beam with

    R* = (1/R_i + 1/R_j)⁻¹                                  (Eq 1)   [m]
    k_n = 4 σ_N R*,  k_t = 4 σ_T R*                         (Eqs 3-4) [N/m]
    k_twist = 8 σ_T R*³,  k_bend = 4 σ_N R*³                (Eqs 5-6) [N·m/rad]

Kinematics (small strain, linearised about the stress-free bonded state; n = l/|l|, l = x_j − x_i
the minimum-image branch vector, the bond is stress-free at creation so there is no geometric
stiffness):

    δ  = (u_j + θ_j × (−a_j n)) − (u_i + θ_i × (a_i n))      relative displacement at the contact
    δ_N = δ·n,  δ_T = δ − δ_N n                              point  [m]
    Δθ = θ_j − θ_i,  θ_N = (Δθ·n) n,  θ_T = Δθ − θ_N          relative rotation  [rad]
    F_on_j = −k_n δ_N n − k_t δ_T = −F_on_i                  (Eqs 3-4)  [N]
    M_on_j = −k_twist θ_N − k_bend θ_T + (−a_j n) × F_on_j    (Eqs 5-6)  [N·m]
    M_on_i = +k_twist θ_N + k_bend θ_T + (a_i n) × F_on_i

The lever arms a_i, a_j follow the explicit engine (`engine/bond_law.py`, `P_FRAC`): "scaled"
(the default), a_i = |l| R_i/(R_i + R_j), a_j = |l| R_j/(R_i + R_j), so that a_i + a_j = |l| and
a rigid rotation of a bonded pair strains nothing even when |l| ≠ R_i + R_j (κ up to 1.075).
"radius" (a_i = R_i, a_j = R_j: contact points on the sphere surfaces, the textbook DEM choice)
is kept for comparison; it is not objective for non-touching pairs.

Periodic homogenisation: u_i = ε·x_i + w_i with the macroscopic (symmetric) strain ε imposed on the
orthorhombic cell and a periodic fluctuation w_i, θ_i (the cell applies no affine rotation). For a
bond, δ = ε·l + w_j − w_i + a_i n × θ_i + a_j n × θ_j. With q = (w, θ) and e the Voigt strain
(xx, yy, zz, yz, xz, xy; engineering shears γ = 2ε_ij), the energy is U = ½ [e q]ᵀ K [e q] and

    C = (K_ee − K_eq K_qq⁻¹ K_qe) / V                        [Pa], Σ = C e

equal to the Love stress (Eq 9) Σ_ab = (1/V) Σ_bonds f_a l_b with f = F_on_i (tension positive)
at equilibrium. The translation null space (3 uniform translations) is removed by pinning one
particle's w; particles with no bond are removed; there is no rotational null space (a uniform
rotation of all particles without translation strains every bond with a nonzero lever arm).

Units: SI (m, Pa, N). Internally lengths are scaled by the mean radius and stresses by max σ_N so
that translational and rotational stiffnesses are of the same order for the factorisation.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, NamedTuple

import numpy as np
import scipy.sparse as sp
import scipy.sparse.csgraph as csgraph
import scipy.sparse.linalg as spla

from engine.bond_law import effective_radius, rankine_stress, stiffnesses
from engine.cell import min_image_np

VOIGT = ("xx", "yy", "zz", "yz", "xz", "xy")
_VOIGT_IJ = ((0, 0), (1, 1), (2, 2), (1, 2), (0, 2), (0, 1))
LEVERS = ("radius", "scaled")


# ---------------------------------------------------------------------------------------------
# One bond
# ---------------------------------------------------------------------------------------------

def bond_stiffnesses(r_i: np.ndarray | float, r_j: np.ndarray | float, sigma_n: np.ndarray | float,
                     sigma_t: np.ndarray | float) -> dict[str, np.ndarray]:
    """Eqs 1, 3-6 (`engine.bond_law`): R* [m], k_n, k_t [N/m], k_twist, k_bend [N·m/rad] of bonds
    with radii r_i, r_j [m]; sigma_n, sigma_t [Pa] are σ_N*, σ_T* (Eq 2 already applied)."""
    rs = effective_radius(np.asarray(r_i, float), np.asarray(r_j, float))
    kn, kt, ktw, kb = stiffnesses(np.asarray(sigma_n, float), np.asarray(sigma_t, float), rs)
    return {"r_star": rs, "k_n": kn, "k_t": kt, "k_twist": ktw, "k_bend": kb}


def _lever_arms(length: np.ndarray, r_i: np.ndarray, r_j: np.ndarray, lever: str) -> tuple[np.ndarray,
                                                                                       np.ndarray]:
    if lever == "radius":
        return r_i.copy(), r_j.copy()
    if lever == "scaled":
        s = length / (r_i + r_j)
        return r_i * s, r_j * s
    raise ValueError(f"lever must be one of {LEVERS}, got {lever!r}")


def _skew(v: np.ndarray) -> np.ndarray:
    """(nb, 3) -> (nb, 3, 3) matrices S with S @ w = v × w."""
    s = np.zeros(v.shape[:-1] + (3, 3))
    s[..., 0, 1], s[..., 0, 2] = -v[..., 2], v[..., 1]
    s[..., 1, 0], s[..., 1, 2] = v[..., 2], -v[..., 0]
    s[..., 2, 0], s[..., 2, 1] = -v[..., 1], v[..., 0]
    return s


def _strain_operator(l: np.ndarray) -> np.ndarray:
    """(nb, 3) branch vectors -> (nb, 3, 6) L with ε·l = L @ e (Voigt e, engineering shears)."""
    L = np.zeros(l.shape[:-1] + (3, 6))
    for col, (a, b) in enumerate(_VOIGT_IJ):
        if a == b:
            L[..., a, col] = l[..., a]
        else:  # ε_ab = ε_ba = γ/2
            L[..., a, col] = 0.5 * l[..., b]
            L[..., b, col] = 0.5 * l[..., a]
    return L


def _bond_operators(l: np.ndarray, r_i: np.ndarray, r_j: np.ndarray, k: dict[str, np.ndarray],
                    lever: str) -> tuple[np.ndarray, np.ndarray]:
    """B (nb, 6, 18) mapping [e(6), w_i, θ_i, w_j, θ_j] -> [δ(3), Δθ(3)], and D (nb, 6, 6)."""
    length = np.linalg.norm(l, axis=-1)
    n = l / length[:, None]
    a_i, a_j = _lever_arms(length, r_i, r_j, lever)
    S = _skew(n)
    eye = np.eye(3)
    nb = l.shape[0]
    B = np.zeros((nb, 6, 18))
    B[:, 0:3, 0:6] = _strain_operator(l)
    B[:, 0:3, 6:9] = -eye
    B[:, 0:3, 9:12] = a_i[:, None, None] * S  # −θ_i × (a_i n) = a_i n × θ_i
    B[:, 0:3, 12:15] = eye
    B[:, 0:3, 15:18] = a_j[:, None, None] * S  # θ_j × (−a_j n) = a_j n × θ_j
    B[:, 3:6, 9:12] = -eye
    B[:, 3:6, 15:18] = eye
    nn = n[:, :, None] * n[:, None, :]
    D = np.zeros((nb, 6, 6))
    D[:, 0:3, 0:3] = k["k_n"][:, None, None] * nn + k["k_t"][:, None, None] * (eye - nn)
    D[:, 3:6, 3:6] = k["k_twist"][:, None, None] * nn + k["k_bend"][:, None, None] * (eye - nn)
    return B, D


def bond_stiffness_matrix(x_i: np.ndarray, x_j: np.ndarray, r_i: float, r_j: float, sigma_n: float,
                          sigma_t: float, lever: str = "scaled") -> np.ndarray:
    """12×12 stiffness [N/m, N/rad, N·m/rad] of one bond in dofs (u_i, θ_i, u_j, θ_j).

    f = −K q gives the forces and moments on (i, j) of Eqs 3-6 for small displacements q.
    """
    l = (np.asarray(x_j, float) - np.asarray(x_i, float))[None, :]
    ri, rj = np.array([r_i], float), np.array([r_j], float)
    k = bond_stiffnesses(ri, rj, np.array([sigma_n], float), np.array([sigma_t], float))
    B, D = _bond_operators(l, ri, rj, k, lever)
    Bq = B[0, :, 6:]
    return Bq.T @ D[0] @ Bq


# ---------------------------------------------------------------------------------------------
# The network
# ---------------------------------------------------------------------------------------------

#: `solver="auto"`: SuperLU below this many particles, AMG-preconditioned CG from it on. Measured on
#: the alumina RVE (4 layers, E_i/E_t = 0.1, machine busy): 13,000 particles direct 17 s, AMG 12.5 s;
#: 40,000 direct 292 s, AMG 39 s (C equal to 2e-15). At E_i/E_t = 1e-3 AMG needs ~140 iterations
#: (13,000: 53 s against 15.6 s direct), so the switch sits where direct's fill starts to dominate.
AMG_ABOVE = 25000
#: The same switch for a network whose softest bond is at least `STIFF_CONTRAST` of its stiffest
#: (~30 AMG iterations): examples/alumina.json at 20,000 particles, three columns, one thread on a
#: busy machine, AMG 21-63 s against SuperLU's factorisation alone 55-98 s (three runs); the
#: 10,000-particle cell of bench/time_to_solution.py's `nacre` case 41 s against 76 s.
AMG_ABOVE_STIFF = 10000
STIFF_CONTRAST = 0.05


def auto_solver(n: int, sigma_n: np.ndarray) -> str:
    """`solver="auto"`'s choice for n particles and bond stiffnesses σ_N [Pa]: 'direct' or 'amg'."""
    s = np.asarray(sigma_n, float)
    stiff = s.size > 0 and s.min() >= STIFF_CONTRAST * s.max()
    return "direct" if n < (AMG_ABOVE_STIFF if stiff else AMG_ABOVE) else "amg"
AMG_MAX_ITERATIONS = 3000


def amg_hierarchy(A: sp.spmatrix, near_null: np.ndarray, **options: Any) -> Any:
    """Smoothed-aggregation AMG of a bond-network stiffness (pyamg), near-null space = the particles'
    rigid-body modes; `options` (max_coarse, coarse_solver, ...) go to pyamg as they are."""
    import pyamg

    return pyamg.smoothed_aggregation_solver(A.tocsr(), B=near_null, strength=("symmetric", {"theta": 0.0}),
                                             smooth=("jacobi", {"omega": 4.0 / 3.0, "degree": 1}), keep=False,
                                             **options)


def rigid_body_modes(x: np.ndarray) -> np.ndarray:
    """(6n, 6) rigid-body modes of particles at x (n, 3), dofs (w, θ) per particle: 3 translations
    (w = e_a) and 3 rotations (w = e_a × (x − x̄), θ = e_a). The near-null space of the bond network's
    stiffness for smoothed aggregation (in a periodic cell the rotations are null only locally)."""
    n = len(x)
    xc = x - x.mean(axis=0)
    B = np.zeros((6 * n, 6))
    for a in range(3):
        B[a::6, a] = 1.0
        e = np.zeros(3)
        e[a] = 1.0
        w = np.cross(e, xc)
        for c in range(3):
            B[c::6, 3 + a] = w[:, c]
        B[3 + a::6, 3 + a] = 1.0
    return B


def minimum_image(position: np.ndarray, box: np.ndarray, pairs: np.ndarray) -> np.ndarray:
    """(nb, 3) branch vectors l = x_j − x_i [m] as minimum images in the orthorhombic cell."""
    return min_image_np(position[pairs[:, 1]] - position[pairs[:, 0]], box)


@dataclass
class BondNetwork:
    """Linear stiffness of an intact periodic bond network, solved once for the unit strains.

    Fields: `C` (6, 6) [Pa] effective Voigt stiffness (order xx, yy, zz, yz, xz, xy; engineering
    shears; entries between two unsolved `columns` are NaN); `volume` [m³]; `n_active` particles
    of the largest bonded cluster (the only one kept); `n_dropped_bonds` bonds of the other
    clusters; `residual` the worst relative residual of the fluctuation solves. `pairs` (and the
    per-bond outputs of `bond_response`) refer to the kept bonds; `_bond_index` maps them back.
    """

    position: np.ndarray
    radius: np.ndarray
    box: np.ndarray
    pairs: np.ndarray
    sigma_n: np.ndarray
    sigma_t: np.ndarray
    lever: str = "scaled"
    solver: str = "cg"
    tol: float = 1e-10
    columns: tuple[int, ...] = (0, 1, 2, 3, 4, 5)
    C: np.ndarray = field(init=False)
    n_dropped_bonds: int = field(init=False)
    volume: float = field(init=False)
    n_active: int = field(init=False)
    residual: float = field(init=False)

    def __post_init__(self) -> None:
        pos = np.asarray(self.position, float)
        rad = np.asarray(self.radius, float)
        box = np.asarray(self.box, float)
        pairs = np.asarray(self.pairs, np.int64).reshape(-1, 2)
        n = pos.shape[0]
        nb = pairs.shape[0]
        if nb == 0:
            raise ValueError("the network has no bond")
        if rad.shape != (n,) or box.shape != (3,):
            raise ValueError("radius must be (n,) and box (3,)")
        s_n = np.broadcast_to(np.asarray(self.sigma_n, float), (nb,)).copy()
        s_t = np.broadcast_to(np.asarray(self.sigma_t, float), (nb,)).copy()
        if np.any(s_n <= 0) or np.any(s_t < 0):
            raise ValueError("sigma_n must be > 0 and sigma_t >= 0 [Pa]")
        # Keep the largest connected cluster of the bond graph: a finite cluster that does not
        # span the cell relaxes to zero stress under any macroscopic strain, and its rigid
        # translations and rotations would make the system singular.
        ncomp, label = csgraph.connected_components(
            sp.coo_matrix((np.ones(nb), (pairs[:, 0], pairs[:, 1])), shape=(n, n)), directed=False)
        deg0 = np.bincount(pairs.ravel(), minlength=n)
        main = np.argmax(np.bincount(label, weights=(deg0 > 0).astype(float)))
        keep = label[pairs[:, 0]] == main
        self.n_dropped_bonds = int(nb - keep.sum())
        pairs, s_n, s_t = pairs[keep], s_n[keep], s_t[keep]
        nb = pairs.shape[0]
        self._bond_index = np.flatnonzero(keep)
        self.sigma_n, self.sigma_t, self.pairs = s_n, s_t, pairs
        # Scale: lengths by the mean radius, stresses by max σ_N (C is then dimensionless).
        self._r0 = float(rad.mean())
        self._s0 = float(s_n.max())
        l = minimum_image(pos, box, pairs) / self._r0
        ri, rj = rad[pairs[:, 0]] / self._r0, rad[pairs[:, 1]] / self._r0
        k = bond_stiffnesses(ri, rj, s_n / self._s0, s_t / self._s0)
        B, D = _bond_operators(l, ri, rj, k, self.lever)
        self._l, self._k, self._B, self._D = l, k, B, D
        self.volume = float(np.prod(box))
        vol = self.volume / self._r0**3
        Kb = np.matmul(B.transpose(0, 2, 1), np.matmul(D, B))  # (nb, 18, 18) = Bᵀ D B
        # Global dof map: 0..5 macroscopic strain, then 6 per particle (w, θ).
        idx = np.empty((nb, 18), np.int64)
        idx[:, 0:6] = np.arange(6)
        idx[:, 6:12] = 6 + 6 * pairs[:, 0:1] + np.arange(6)
        idx[:, 12:18] = 6 + 6 * pairs[:, 1:2] + np.arange(6)
        rows = np.repeat(idx, 18, axis=1).ravel()
        cols = np.tile(idx, (1, 18)).ravel()
        ndof = 6 + 6 * n
        K = sp.csr_matrix((Kb.ravel(), (rows, cols)), shape=(ndof, ndof))
        # Free dofs: particles with bonds, minus the pinned translation of the first of them.
        deg = np.bincount(pairs.ravel(), minlength=n)
        active = np.flatnonzero(deg > 0)
        self.n_active = int(active.size)
        free = (6 + 6 * active[:, None] + np.arange(6)).ravel()
        free = free[3:]  # pin w of the first active particle (uniform translation null space)
        self._free = free
        Kqq = K[free][:, free].tocsc()
        if self.solver == "auto":
            self.solver = auto_solver(n, s_n)
        if self.solver == "amg":
            self._near_null = rigid_body_modes(pos / self._r0)[free - 6]
        if self.solver == "cg":
            blocks = np.zeros((n, 6, 6))
            np.add.at(blocks, pairs[:, 0], Kb[:, 6:12, 6:12])
            np.add.at(blocks, pairs[:, 1], Kb[:, 12:18, 12:18])
            blocks[deg == 0] = np.eye(6)
            inv = np.linalg.inv(blocks)
            bi = 6 * np.arange(n)[:, None, None] + np.arange(6)[None, :, None]
            bj = 6 * np.arange(n)[:, None, None] + np.arange(6)[None, None, :]
            P = sp.csr_matrix((inv.ravel(), (np.broadcast_to(bi, inv.shape).ravel(),
                                            np.broadcast_to(bj, inv.shape).ravel())), shape=(6 * n, 6 * n))
            self._block_jacobi = P[free - 6][:, free - 6].tocsr()
        Kqe = K[free][:, :6].toarray()
        Kee = K[:6, :6].toarray()
        cols = sorted(set(int(c) for c in self.columns))
        X = np.zeros((free.size, 6))
        X[:, cols] = self._solve(Kqq, -Kqe[:, cols])
        res = np.linalg.norm(Kqq @ X[:, cols] + Kqe[:, cols], axis=0) / np.maximum(
            np.linalg.norm(Kqe[:, cols], axis=0), 1e-300)
        self.residual = float(res.max())
        self._X = X  # (nfree, 6): fluctuation per unit Voigt strain (zero in unsolved columns)
        C = (Kee + Kqe.T @ X) / vol  # column c exact where c was solved
        C = np.where(np.isin(np.arange(6), cols)[None, :], C, C.T)  # rows by symmetry
        C = 0.5 * (C + C.T)
        unknown = np.setdiff1d(np.arange(6), cols)
        C[np.ix_(unknown, unknown)] = np.nan  # needs both strains solved
        self.C = C * self._s0

    def _solve(self, A: sp.csc_matrix, rhs: np.ndarray) -> np.ndarray:
        if self.solver == "direct":  # SuperLU; exact but ~10x slower than CG at 7000 particles
            lu = spla.splu(A, permc_spec="MMD_AT_PLUS_A", diag_pivot_thresh=0.0,
                           options={"SymmetricMode": True})
            X = lu.solve(rhs)
        elif self.solver == "amg":
            # CG preconditioned by smoothed-aggregation algebraic multigrid (pyamg) whose near-null
            # space is the 6 rigid-body modes of the particles: ~30 iterations at E_i/E_t = 0.1,
            # ~140 at 1e-3, independent of n; 7x faster than SuperLU at 40,000 particles
            ml = amg_hierarchy(A, self._near_null, max_coarse=500)
            X = np.zeros_like(rhs)
            for c in range(rhs.shape[1]):
                if not np.any(rhs[:, c]):
                    continue
                X[:, c] = ml.solve(rhs[:, c], tol=self.tol, accel="cg", maxiter=AMG_MAX_ITERATIONS)
                r = np.linalg.norm(A @ X[:, c] - rhs[:, c]) / np.linalg.norm(rhs[:, c])
                if not r < 10 * self.tol:
                    raise RuntimeError(f"AMG-CG did not converge: relative residual {r:.2e} after "
                                       f"{AMG_MAX_ITERATIONS} iterations")
        elif self.solver == "cg":
            # CG preconditioned by the inverse 6×6 particle blocks (translation-rotation coupling
            # of each particle); stops at relative residual `tol` per right-hand side.
            M = self._block_jacobi
            X = np.zeros_like(rhs)
            for c in range(rhs.shape[1]):
                if not np.any(rhs[:, c]):
                    continue
                X[:, c], info = spla.cg(A, rhs[:, c], rtol=self.tol, atol=0.0, M=M, maxiter=20 * A.shape[0])
                if info != 0:
                    raise RuntimeError(f"CG did not converge (info={info})")
        else:
            raise ValueError("solver must be 'direct', 'cg', 'amg' or 'auto'")
        if not np.all(np.isfinite(X)):
            raise RuntimeError("singular bond network (a floppy particle or cluster)")
        return X

    # -- fields for one imposed macroscopic strain ------------------------------------------
    def fluctuation(self, strain: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Fluctuation w (n, 3) [m] and rotation θ (n, 3) [rad] for a Voigt strain e (6,)."""
        e = np.asarray(strain, float)
        q = np.zeros(6 + 6 * self.position.shape[0])
        q[self._free] = self._X @ e
        q = q[6:].reshape(-1, 6)
        return q[:, :3] * self._r0, q[:, 3:].copy()

    def bond_response(self, strain: np.ndarray) -> dict[str, np.ndarray]:
        """Per-bond forces for the Voigt strain e (6,) at equilibrium.

        Returns `force_i` (nb, 3) [N] the force on i (tension: along +n), `normal_force` (nb,) [N]
        N = k_n δ_N (tension positive), `tangential_force` (nb,) [N] |T|, `twist_moment`,
        `bend_moment` (nb,) [N·m] magnitudes, `r_star` (nb,) [m].
        """
        e = np.asarray(strain, float)
        w, th = self.fluctuation(e)
        q = np.concatenate([w / self._r0, th], axis=1)
        p = self.pairs
        full = np.concatenate([np.broadcast_to(e, (p.shape[0], 6)), q[p[:, 0]], q[p[:, 1]]], axis=1)
        d = np.einsum("bij,bj->bi", self._B, full)  # [δ, Δθ] (scaled)
        f = np.einsum("bij,bj->bi", self._D, d)  # [F_on_i, M_on_i-part] (scaled)
        n = self._l / np.linalg.norm(self._l, axis=1)[:, None]
        fscale = self._s0 * self._r0**2
        mscale = self._s0 * self._r0**3
        fi = f[:, :3] * fscale
        N = np.einsum("bi,bi->b", fi, n)
        T = np.linalg.norm(fi - N[:, None] * n, axis=1)
        Mn = np.einsum("bi,bi->b", f[:, 3:], n)
        Mt = np.linalg.norm(f[:, 3:] - Mn[:, None] * n, axis=1)
        return {"force_i": fi, "normal_force": N, "tangential_force": T, "twist_moment": np.abs(Mn) * mscale,
                "bend_moment": Mt * mscale, "r_star": self._k["r_star"] * self._r0}

    def love_stress(self, strain: np.ndarray) -> np.ndarray:
        """Eq 9: Σ_ab = (1/V) Σ_bonds f_a l_b [Pa], (3, 3), f the force on i, l = x_j − x_i."""
        fi = self.bond_response(strain)["force_i"]
        return fi.T @ (self._l * self._r0) / self.volume


def elastic_response(position: np.ndarray, radius: np.ndarray, box: np.ndarray, pairs: np.ndarray,
                     sigma_n: np.ndarray | float, sigma_t: np.ndarray | float, *, lever: str = "scaled",
                     solver: str = "cg", tol: float = 1e-10,
                     columns: tuple[int, ...] = (0, 1, 2, 3, 4, 5)) -> np.ndarray:
    """Effective small-strain stiffness C (6, 6) [Pa] of the intact bond network.

    position (n, 3) [m], radius (n,) [m], box (3,) [m] orthorhombic periodic cell, pairs (nb, 2)
    bonded pairs, sigma_n, sigma_t [Pa] scalars or per bond. Voigt order xx, yy, zz, yz, xz, xy with
    engineering shear strains, Σ = C e. See the module docstring for the kinematics. `columns`
    selects the unit strains solved (one linear solve each): (0, 1, 2) gives the normal 3×3 block
    and the normal-shear coupling (enough for `youngs_modulus_and_poisson` and `rve_moduli`).
    solver: "cg" (block-Jacobi conjugate gradient to relative residual `tol`), "direct" (SuperLU),
    "amg" (conjugate gradient preconditioned by smoothed-aggregation AMG, to `tol`), or "auto"
    (direct below `AMG_ABOVE` particles, amg from it on).
    """
    return BondNetwork(position, radius, box, pairs, sigma_n, sigma_t, lever=lever, solver=solver, tol=tol,
                       columns=columns).C


# ---------------------------------------------------------------------------------------------
# Mixed controls of the explicit engine, from C
# ---------------------------------------------------------------------------------------------

_AXIS = {"x": 0, "y": 1, "z": 2}


def loading_response(C: np.ndarray, direction: str = "x", lateral: str = "fixed") -> tuple[np.ndarray,
                                                                                         np.ndarray]:
    """Voigt strain e (6,) and stress Σ (6,) [Pa] per unit imposed strain along `direction`.

    Orthorhombic cell, shears held at zero (as in the explicit engine). lateral="fixed": the other
    two normal strains are zero (Sec. 3.2, plane-strain tests); lateral="free": the other two normal
    stresses are zero (Sec. 2.5 tension tests); lateral="free_plane": the in-plane lateral stress is
    zero and ε_zz = 0 (the RVE's free lateral boundary); lateral="shear": pure shear (see below).
    """
    a = _AXIS[direction]
    e = np.zeros(6)
    e[a] = 1.0
    if lateral in ("free", "free_plane"):
        # free: both other normal stresses zero; free_plane: the in-plane lateral one only (x-y plane,
        # ε_zz = 0: the plane-strain RVE)
        if lateral == "free_plane" and a == 2:
            raise ValueError("lateral 'free_plane' loads x or y (the z axis is the plane-strain one)")
        o = [1 - a] if lateral == "free_plane" else [b for b in range(3) if b != a]
        Coo = C[np.ix_(o, o)]
        e[o] = -np.linalg.solve(Coo, C[o, a])
    elif lateral == "shear":
        # pure shear (Sec. 2.5) in the orthorhombic cell: Σ_bb = −Σ_aa on the partner axis
        # b = (a + 1) mod 3, Σ_cc = 0 on the third: Σ = diag(τ, −τ, 0), a shear τ on the 45° planes
        b, c = (a + 1) % 3, (a + 2) % 3
        M = np.array([[C[b, b] + C[a, b], C[b, c] + C[a, c]], [C[c, b], C[c, c]]])
        rhs = -np.array([C[b, a] + C[a, a], C[c, a]])
        e[[b, c]] = np.linalg.solve(M, rhs)
    elif lateral != "fixed":
        raise ValueError("lateral must be 'fixed', 'free', 'free_plane' or 'shear'")
    return e, C @ e


def pure_shear_modulus(C: np.ndarray, direction: str = "x") -> float:
    """Shear modulus G [Pa] of the pure-shear test (lateral = "shear"): G = τ/γ, τ = Σ_aa,
    γ = ε_aa − ε_bb (the engineering shear strain on the 45° planes). Isotropy: G = E/(2(1 + ν))."""
    a = _AXIS[direction]
    e, s = loading_response(C, direction, "shear")
    return float(s[a] / (e[a] - e[(a + 1) % 3]))


def youngs_modulus_and_poisson(C: np.ndarray, direction: str = "x") -> tuple[float, float]:
    """E [Pa] and ν of a tension test along `direction` with both lateral stresses free (3D).

    E = Σ_aa/ε_aa, ν = −(ε_bb + ε_cc)/(2 ε_aa) (mean of the two lateral contractions).
    """
    a = _AXIS[direction]
    e, s = loading_response(C, direction, "free")
    o = [b for b in range(3) if b != a]
    return float(s[a] / e[a]), float(-0.5 * (e[o[0]] + e[o[1]]) / e[a])


class RveModuli(NamedTuple):
    """E_x, E_y [Pa] of Eqs 22-23; unpacks as a pair and reads as a mapping (`m["E_x"]`)."""

    E_x: float
    E_y: float

    def __getitem__(self, key):  # type: ignore[override]
        return getattr(self, key) if isinstance(key, str) else tuple.__getitem__(self, key)


def rve_moduli(C_or_position: np.ndarray, *network: Any, **options: Any) -> RveModuli:
    """E_x, E_y [Pa] of Eqs 22-23 (plane strain), from C or from the network itself.

    `rve_moduli(C)` with C (6, 6) [Pa], or `rve_moduli(position, radius, box, pairs, sigma_n,
    sigma_t, **options)` (the arguments of `elastic_response`; only the two unit strains the tests
    need are solved). Axial test ε_xx with ε_yy = ε_zz = 0: Σ^ax = C[:, 0]; transverse ε_yy with
    ε_xx = ε_zz = 0: Σ^tr = C[:, 1]. Eq 22: E_x = C11 − (C12/C22) C21; Eq 23: E_y = C22 − (C21/C11)
    C12. For an isotropic solid both equal E/(1 − ν²).
    """
    if network:
        options.setdefault("columns", (0, 1))
        C = elastic_response(C_or_position, *network, **options)
    else:
        C = np.asarray(C_or_position, float)
    ax = C[:, 0]
    tr = C[:, 1]
    e_x = ax[0] - (tr[0] / tr[1]) * ax[1]  # Eq 22
    e_y = tr[1] - (ax[1] / ax[0]) * tr[0]  # Eq 23
    return RveModuli(float(e_x), float(e_y))


def isotropic_projection(C: np.ndarray) -> dict[str, float]:
    """Closest isotropic (λ, μ) to C (Frobenius norm in Voigt with engineering shear) and the
    relative anisotropy |C − C_iso| / |C_iso|; E [Pa], ν of the projection."""
    # Isotropic Voigt basis: J-part (λ on normal block), I-part (2μ on normal diag, μ on shear diag).
    A = np.zeros((6, 6))
    A[:3, :3] = 1.0
    Bm = np.diag([2.0, 2.0, 2.0, 1.0, 1.0, 1.0])
    M = np.array([[np.sum(A * A), np.sum(A * Bm)], [np.sum(A * Bm), np.sum(Bm * Bm)]])
    lam, mu = np.linalg.solve(M, [np.sum(A * C), np.sum(Bm * C)])
    Ciso = lam * A + mu * Bm
    return {"lambda": float(lam), "mu": float(mu), "E": float(mu * (3 * lam + 2 * mu) / (lam + mu)),
            "nu": float(lam / (2 * (lam + mu))),
            "anisotropy": float(np.linalg.norm(C - Ciso) / np.linalg.norm(Ciso))}


# ---------------------------------------------------------------------------------------------
# First bond break (Eq 7) from the linear solution
# ---------------------------------------------------------------------------------------------

def first_break_stress(network: BondNetwork, strength: np.ndarray | float, direction: str = "x",
                       lateral: str = "free") -> dict[str, float]:
    """Macroscopic stress Σ [Pa] and strain at which the first bond reaches σ_Rc (Eq 7), linear.

    A lower bound of the tensile strength (the peak comes after some damage); used as a cheap check.
    """
    e, s = loading_response(network.C, direction, lateral)
    r = network.bond_response(e)
    sbr = rankine_stress(r["normal_force"], r["tangential_force"], r["r_star"])
    ratio = np.broadcast_to(np.asarray(strength, float), sbr.shape)
    scale = float(np.min(ratio / np.maximum(sbr, 1e-300)))
    a = _AXIS[direction]
    return {"stress": float(s[a] * scale), "strain": scale, "bond": int(np.argmin(ratio / np.maximum(sbr, 1e-300)))}
