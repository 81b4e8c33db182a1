"""The assembled fluctuation stiffness of a periodic bond network, updated in place bond by bond.

Shared by the routes without time stepping (`engine.sequential_linear`, `engine.implicit`). Scaled
units, as in `engine.static_solve.BondNetwork`: lengths by the mean radius r0, stresses by the
largest σ_N s0. Dofs: the macroscopic Voigt strain e (6) and, per particle, the fluctuation w and
rotation θ (6); bond b's relative motion is δ_b = B_b [e, w_i, θ_i, w_j, θ_j] (Eqs 3-6 through
`static_solve._bond_operators`, the explicit kernel's lever arms).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from engine.static_solve import _bond_operators, bond_stiffnesses, minimum_image, rigid_body_modes

#: regularisation of the fluctuation stiffness (relative to its mean diagonal): removes the uniform
#: translation null space and that of a cluster cut loose by breaks; 1e-12 moves no force visibly
REGULARIZATION = 1e-12


@dataclass
class NetworkLoadingInput:
    """The inputs every route without time stepping takes [SI]: positions (n, 3) [m], radii (n,) [m],
    box (3,) [m], pairs (nb, 2), per-bond σ_N*, σ_T*, σ_Rc (nb,) [Pa], bond phases (nb,) (0 tablet,
    1 interface, 2 mixed), the loaded `direction` ('x', 'y') and `max_strain` (None: to failure)."""

    position: np.ndarray
    radius: np.ndarray
    box: np.ndarray
    pairs: np.ndarray
    sigma_n: np.ndarray
    sigma_t: np.ndarray
    strength: np.ndarray
    bond_phase: np.ndarray
    direction: str = "x"
    max_strain: float | None = None


class FluctuationStiffness:
    """A = Σ_b B_qᵀ D_b B_q (+ regularisation) (6n × 6n, CSR), K_qe (6n × 6) and K_ee (6 × 6) of the
    bonds, with the per-bond operators: `B` (nb, 6, 18), `D` (nb, 6, 6), `k` (R*, k_n, k_t, k_twist,
    k_bend, scaled), `normal` (nb, 3) bond directions of the packing, `dof` (nb, 12) each bond's
    particle dofs, `vol` the scaled cell volume, `near_null` the particles' rigid-body modes (AMG)."""

    def __init__(self, position: np.ndarray, radius: np.ndarray, box: np.ndarray, pairs: np.ndarray,
                 sigma_n: np.ndarray, sigma_t: np.ndarray) -> None:
        pos = np.asarray(position, float)
        rad = np.asarray(radius, float)
        pairs = np.asarray(pairs, np.int64).reshape(-1, 2)
        n = len(rad)
        self.r0 = float(rad.mean())
        self.s0 = float(np.max(sigma_n))
        l = minimum_image(pos, np.asarray(box, float), pairs) / self.r0
        ri, rj = rad[pairs[:, 0]] / self.r0, rad[pairs[:, 1]] / self.r0
        self.k = bond_stiffnesses(ri, rj, np.asarray(sigma_n, float) / self.s0, np.asarray(sigma_t, float) / self.s0)
        self.B, self.D = _bond_operators(l, ri, rj, self.k, "scaled")
        self.normal = l / np.linalg.norm(l, axis=1)[:, None]
        self.vol = float(np.prod(box)) / self.r0**3
        self.dof = np.concatenate([6 * pairs[:, 0:1] + np.arange(6), 6 * pairs[:, 1:2] + np.arange(6)], axis=1)
        Kb = np.einsum("bki,bkl,blj->bij", self.B, self.D, self.B)  # (nb, 18, 18)
        rows = np.repeat(self.dof, 12, axis=1).ravel()
        cols = np.tile(self.dof, (1, 12)).ravel()
        A = sp.csr_matrix((Kb[:, 6:, 6:].ravel(), (rows, cols)), shape=(6 * n, 6 * n))
        A.sum_duplicates()
        reg = REGULARIZATION * float(A.diagonal().mean())
        A = (A + reg * sp.identity(6 * n, format="csr")).tocsr()
        A.sort_indices()
        self.A = A
        self.n6 = 6 * n
        self._keys = np.repeat(np.arange(6 * n, dtype=np.int64), np.diff(A.indptr)) * (6 * n) + A.indices
        self.Kqe = np.zeros((6 * n, 6))
        np.add.at(self.Kqe, self.dof.ravel(), Kb[:, 6:, 0:6].reshape(-1, 6))
        self.Kee = Kb[:, 0:6, 0:6].sum(axis=0)
        self.near_null = rigid_body_modes(pos / self.r0)

    def bond_block(self, b: int, D: np.ndarray | None = None) -> np.ndarray:
        """(18, 18) B_bᵀ D B_b of bond b (its intact D unless one is given)."""
        Bb = self.B[b]
        return Bb.T @ (self.D[b] if D is None else D) @ Bb

    def add(self, b: int, dK: np.ndarray) -> None:
        """Add an (18, 18) block change of bond b to A, K_qe and K_ee in place (A's pattern is fixed:
        every bond's block is in it from the assembly)."""
        dof = self.dof[b]
        keys = np.repeat(dof, 12) * self.n6 + np.tile(dof, 12)
        np.add.at(self.A.data, np.searchsorted(self._keys, keys), dK[6:, 6:].ravel())
        np.add.at(self.Kqe, dof, dK[6:, 0:6])
        self.Kee += dK[0:6, 0:6]

    def pin_translation(self, particle: int = 0) -> None:
        """Add a spring of A's mean diagonal stiffness to the three translation dofs of one particle.

        The fluctuations of a periodic network are defined up to a uniform translation (A's null
        space, otherwise held only by the 1e-12 regularisation, which leaves A ~1e12-conditioned and
        a direct solve ~1e-5 accurate). The residual forces of any state sum to zero over the particles
        (bond forces act in pairs), so the pinned solve differs from the free one by a rigid translation
        only: no force, stress or energy changes."""
        dofs = 6 * particle + np.arange(3)
        k = float(self.A.diagonal().mean())
        self.A.data[np.searchsorted(self._keys, dofs * self.n6 + dofs)] += k

