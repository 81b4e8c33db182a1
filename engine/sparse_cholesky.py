"""A sparse Cholesky factor L Lᵀ = P A Pᵀ that is updated in place when a bond changes.

Breaking a bond, or a broken bond coming into contact, changes the stiffness by the bond's block
B_bᵀ ΔD B_b: a symmetric change of rank ≤ 6 on its two particles' 12 dofs. A fresh factorisation
per event costs ~50 solves at 3,000 particles (SuperLU, measured in `bench/time_to_solution.py`);
an update or downdate of the factor by each rank-one term (Gill, Golub, Murray & Saunders 1974,
method C1, along the elimination tree: Davis & Hager 1999) costs a fraction of one solve, so each
state after a break is solved exactly with the factor of its own tangent.

The symbolic factorisation is that of the intact network's pattern: every later matrix is that
pattern with some bond blocks removed or re-added, so its factor's pattern is contained in this one
(the two particles' 12 dofs form a clique of the pattern, which lies on one path of the elimination
tree: an update touches only that path). The fill-reducing order is minimum degree on the particle
graph (SuperLU's MMD on AᵀA + A, `scipy`), each particle's 6 dofs kept together.

Written from the published algorithms (up-looking Cholesky, elimination tree by path compression);
no code of CHOLMOD or CSparse (LGPL/GPL) is used.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla
from numba import njit

#: a rank-one term whose eigenvalue is below this fraction of the largest is dropped (round-off of
#: the block's eigen-decomposition; the factor is a CG preconditioner, so dropping costs iterations,
#: never accuracy)
RANK_TOLERANCE = 1e-13


class NotPositiveDefinite(RuntimeError):
    """A downdate (or the factorisation) met a non-positive pivot: refactor from the matrix."""


@njit(cache=True)
def _etree(Cp: np.ndarray, Ci: np.ndarray, n: int) -> np.ndarray:
    """Elimination tree of the symmetric pattern (upper part of each column used), by path compression."""
    parent = np.full(n, -1, np.int64)
    ancestor = np.full(n, -1, np.int64)
    for k in range(n):
        for p in range(Cp[k], Cp[k + 1]):
            i = Ci[p]
            while i != -1 and i < k:
                inext = ancestor[i]
                ancestor[i] = k
                if inext == -1:
                    parent[i] = k
                i = inext
    return parent


@njit(cache=True)
def _ereach(Cp: np.ndarray, Ci: np.ndarray, k: int, parent: np.ndarray, s: np.ndarray, w: np.ndarray) -> int:
    """Pattern of row k of L (columns < k) into s[top:n]; w is a mark array (w[j] == k: marked)."""
    n = len(parent)
    top = n
    w[k] = k
    for p in range(Cp[k], Cp[k + 1]):
        i = Ci[p]
        if i > k:
            continue
        length = 0
        while w[i] != k:
            s[length] = i
            length += 1
            w[i] = k
            i = parent[i]
        while length > 0:
            top -= 1
            length -= 1
            s[top] = s[length]
    return top


@njit(cache=True)
def _column_counts(Cp: np.ndarray, Ci: np.ndarray, parent: np.ndarray) -> np.ndarray:
    """Entries per column of L (diagonal included), from the row patterns."""
    n = len(parent)
    counts = np.ones(n, np.int64)
    s = np.empty(n, np.int64)
    w = np.full(n, -1, np.int64)
    for k in range(n):
        top = _ereach(Cp, Ci, k, parent, s, w)
        for t in range(top, n):
            counts[s[t]] += 1
    return counts


@njit(cache=True)
def _numeric(Cp: np.ndarray, Ci: np.ndarray, Cx: np.ndarray, parent: np.ndarray, Lp: np.ndarray,
             Li: np.ndarray, Lx: np.ndarray) -> int:
    """Up-looking Cholesky into the preallocated (Lp, Li, Lx): row k of L from the sparse triangular
    solve L[:k,:k] l = C[:k, k]. Columns hold the diagonal first, rows ascending. Returns -1, or the
    column whose pivot was not positive."""
    n = len(parent)
    c = Lp[:-1].copy()
    s = np.empty(n, np.int64)
    w = np.full(n, -1, np.int64)
    x = np.zeros(n)
    for k in range(n):
        top = _ereach(Cp, Ci, k, parent, s, w)
        x[k] = 0.0
        for p in range(Cp[k], Cp[k + 1]):
            if Ci[p] <= k:
                x[Ci[p]] = Cx[p]
        d = x[k]
        x[k] = 0.0
        for t in range(top, n):
            i = s[t]
            lki = x[i] / Lx[Lp[i]]
            x[i] = 0.0
            for p in range(Lp[i] + 1, c[i]):
                x[Li[p]] -= Lx[p] * lki
            d -= lki * lki
            p = c[i]
            c[i] += 1
            Li[p] = k
            Lx[p] = lki
        if d <= 0.0:
            return k
        p = c[k]
        c[k] += 1
        Li[p] = k
        Lx[p] = np.sqrt(d)
    return -1


@njit(cache=True)
def _updown(Lp: np.ndarray, Li: np.ndarray, Lx: np.ndarray, parent: np.ndarray, wi: np.ndarray,
            wx: np.ndarray, sigma: float, work: np.ndarray) -> bool:
    """L Lᵀ ± w wᵀ in place (sigma = +1 update, −1 downdate), w sparse (indices wi, values wx, in the
    factor's order), along the elimination-tree path from w's first index (method C1). False if a
    downdate loses positive definiteness (L is then invalid: refactor)."""
    f = wi[0]
    for t in range(1, len(wi)):
        if wi[t] < f:
            f = wi[t]
    j = f
    while j != -1:
        work[j] = 0.0
        j = parent[j]
    for t in range(len(wi)):
        work[wi[t]] = wx[t]
    beta = 1.0
    j = f
    while j != -1:
        p = Lp[j]
        alpha = work[j] / Lx[p]
        beta2 = beta * beta + sigma * alpha * alpha
        if beta2 <= 0.0:
            return False
        beta2 = np.sqrt(beta2)
        if sigma > 0:
            delta = beta / beta2
            gamma = alpha / (beta2 * beta)
            Lx[p] = delta * Lx[p] + gamma * work[j]
        else:
            delta = beta2 / beta
            gamma = -alpha / (beta2 * beta)
            Lx[p] = delta * Lx[p]
        beta = beta2
        for q in range(p + 1, Lp[j + 1]):
            w1 = work[Li[q]]
            w2 = w1 - alpha * Lx[q]
            work[Li[q]] = w2
            Lx[q] = delta * Lx[q] + gamma * (w1 if sigma > 0 else w2)
        j = parent[j]
    return True


@njit(cache=True)
def _solve(Lp: np.ndarray, Li: np.ndarray, Lx: np.ndarray, b: np.ndarray) -> np.ndarray:
    """x = (L Lᵀ)⁻¹ b (in the factor's order)."""
    n = len(b)
    x = b.copy()
    for j in range(n):
        x[j] /= Lx[Lp[j]]
        xj = x[j]
        for p in range(Lp[j] + 1, Lp[j + 1]):
            x[Li[p]] -= Lx[p] * xj
    for j in range(n - 1, -1, -1):
        acc = x[j]
        for p in range(Lp[j] + 1, Lp[j + 1]):
            acc -= Lx[p] * x[Li[p]]
        x[j] = acc / Lx[Lp[j]]
    return x


def block_order(A: sp.spmatrix, block: int = 6) -> np.ndarray:
    """A fill-reducing symmetric order of A's dofs: minimum degree (SuperLU's MMD on AᵀA + A) on the
    graph of its `block`-dof nodes, each node's dofs kept consecutive."""
    A = sp.csr_matrix(A)
    n = A.shape[0] // block
    coo = A.tocoo()
    G = sp.csc_matrix((np.ones(coo.nnz), (coo.row // block, coo.col // block)), shape=(n, n))
    G = G + sp.identity(n, format="csc") * (n + 1.0)  # diagonally dominant: no pivoting moves the order
    perm_c = spla.splu(G, permc_spec="MMD_AT_PLUS_A", diag_pivot_thresh=0.0,
                       options={"SymmetricMode": True}).perm_c
    nodes = np.argsort(perm_c)  # nodes[k]: the node eliminated k-th
    return (block * nodes[:, None] + np.arange(block)).ravel()


class UpdatableCholesky:
    """L Lᵀ = P A Pᵀ of a symmetric positive definite A (n × n, any scipy format), with
    `update(dofs, dK)` for a symmetric block change dK (m × m) on the dofs `dofs` (m,), `refactor(A)`
    for a matrix of the same pattern (or a subset of it) and `solve(b)`.

    `order` (n,) is the elimination order (`block_order` if None). `nnz` is the factor's entries.
    """

    def __init__(self, A: sp.spmatrix, order: np.ndarray | None = None) -> None:
        A = sp.csc_matrix(A)
        self.n = A.shape[0]
        self.order = block_order(A) if order is None else np.asarray(order, np.int64)
        self.position = np.empty(self.n, np.int64)
        self.position[self.order] = np.arange(self.n)
        C = self._permuted(A)
        self.parent = _etree(C.indptr.astype(np.int64), C.indices.astype(np.int64), self.n)
        counts = _column_counts(C.indptr.astype(np.int64), C.indices.astype(np.int64), self.parent)
        self.Lp = np.concatenate([[0], np.cumsum(counts)]).astype(np.int64)
        self.Li = np.empty(int(self.Lp[-1]), np.int64)
        self.Lx = np.empty(int(self.Lp[-1]))
        self._work = np.zeros(self.n)
        self.updates = 0
        self.refactor(A)

    @property
    def nnz(self) -> int:
        return int(self.Lp[-1])

    @property
    def factor_cost_solves(self) -> float:
        """A factorisation's cost in solves, from their flops: Σ_j c_j² against 4 nnz(L) (c_j the
        entries of column j; measured at 3,000 particles: 126 by flops, 145 by wall time)."""
        c = np.diff(self.Lp).astype(float)
        return float(np.sum(c * c)) / (4.0 * self.nnz)

    def _permuted(self, A: sp.spmatrix) -> sp.csc_matrix:
        o = self.order
        C = sp.csc_matrix(A)[o][:, o].tocsc()
        C.sort_indices()
        return C

    def refactor(self, A: sp.spmatrix) -> None:
        """Numeric factorisation of A (its pattern within the symbolic one)."""
        C = self._permuted(A)
        bad = _numeric(C.indptr.astype(np.int64), C.indices.astype(np.int64), C.data.astype(float),
                       self.parent, self.Lp, self.Li, self.Lx)
        if bad >= 0:
            raise NotPositiveDefinite(f"sparse Cholesky: pivot {bad} of {self.n} is not positive")

    def update(self, dofs: np.ndarray, dK: np.ndarray) -> None:
        """L Lᵀ += P E dK Eᵀ Pᵀ (E selects `dofs`): one rank-one update (or downdate) per eigenvalue
        of dK; raises NotPositiveDefinite when a downdate fails (L must then be refactored)."""
        lam, V = np.linalg.eigh(0.5 * (dK + dK.T))
        big = float(np.max(np.abs(lam))) if lam.size else 0.0
        if big == 0.0:
            return
        wi = self.position[np.asarray(dofs, np.int64)]
        # updates first: a downdate after them is better conditioned
        for m in np.argsort(-lam):
            if abs(lam[m]) <= RANK_TOLERANCE * big:
                continue
            wx = np.sqrt(abs(lam[m])) * V[:, m]
            if not _updown(self.Lp, self.Li, self.Lx, self.parent, wi, wx, 1.0 if lam[m] > 0 else -1.0,
                           self._work):
                raise NotPositiveDefinite("sparse Cholesky: a downdate lost positive definiteness")
            self.updates += 1

    def solve(self, b: np.ndarray) -> np.ndarray:
        """x = A⁻¹ b."""
        y = _solve(self.Lp, self.Li, self.Lx, np.ascontiguousarray(b, float)[self.order])
        x = np.empty_like(y)
        x[self.order] = y
        return x
