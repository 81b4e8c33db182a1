"""The updatable sparse Cholesky factor (engine.sparse_cholesky) against dense linear algebra.

A well-conditioned SPD matrix of the implicit route's shape (6-dof nodes coupled by bond blocks on a
periodic grid), so that round-off is ~1e-15 and the tolerances can be 1e-10: the factor's solve,
the factor after bond blocks are removed and added back by rank-one downdates and updates (equal to
a fresh factorisation of the changed matrix), and a downdate that would make it indefinite.
"""

from __future__ import annotations

import numpy as np
import pytest
import scipy.sparse as sp

from engine.sparse_cholesky import NotPositiveDefinite, UpdatableCholesky


def _bond_matrix(nx: int = 8, ny: int = 5, seed: int = 0) -> tuple[sp.csr_matrix, list, list]:
    """A = Σ_b E_bᵀ K_b E_b + I on a periodic nx × ny grid of 6-dof nodes (K_b random PSD 12 × 12, rank 6,
    as a bond block is); returns A, the bonds' dofs and blocks."""
    rng = np.random.default_rng(seed)
    n = nx * ny
    dofs, blocks = [], []
    for i in range(nx):
        for j in range(ny):
            a = i * ny + j
            for b in (((i + 1) % nx) * ny + j, i * ny + (j + 1) % ny):
                G = rng.standard_normal((6, 12))
                dofs.append(np.concatenate([6 * a + np.arange(6), 6 * b + np.arange(6)]))
                blocks.append(G.T @ G)
    rows = np.concatenate([np.repeat(d, 12) for d in dofs])
    cols = np.concatenate([np.tile(d, 12) for d in dofs])
    A = sp.csr_matrix((np.concatenate([K.ravel() for K in blocks]), (rows, cols)), shape=(6 * n, 6 * n))
    return (A + sp.identity(6 * n)).tocsr(), dofs, blocks


def test_solve_matches_dense() -> None:
    A, _, _ = _bond_matrix()
    b = np.random.default_rng(1).standard_normal(A.shape[0])
    ch = UpdatableCholesky(A)
    x = ch.solve(b)
    # cond(A) ~ 1e3 here: a backward-stable factor solves to ~1e-13 relative
    assert np.linalg.norm(x - np.linalg.solve(A.toarray(), b)) <= 1e-10 * np.linalg.norm(x)
    # the factor has at least the lower triangle of A's pattern (fill is extra)
    assert ch.nnz >= (A.nnz + A.shape[0]) // 2


def test_downdates_and_updates_equal_a_fresh_factorisation() -> None:
    A, dofs, blocks = _bond_matrix()
    ch = UpdatableCholesky(A)
    dense = A.toarray()
    removed = [3, 17, 18, 40, 61]
    for m in removed:  # a bond breaks: its block leaves the matrix (downdates)
        ch.update(dofs[m], -blocks[m])
        dense[np.ix_(dofs[m], dofs[m])] -= blocks[m]
    for m in removed[:2]:  # a broken bond comes into contact: half its block comes back (updates)
        ch.update(dofs[m], 0.5 * blocks[m])
        dense[np.ix_(dofs[m], dofs[m])] += 0.5 * blocks[m]
    b = np.random.default_rng(2).standard_normal(A.shape[0])
    x = ch.solve(b)
    # 6 rank-one terms per block, 40 in all: each is backward stable, so the error stays ~1e-13
    assert np.linalg.norm(x - np.linalg.solve(dense, b)) <= 1e-10 * np.linalg.norm(x)
    # the updated factor itself: L Lᵀ equals the changed matrix in the factor's order
    cols = np.repeat(np.arange(ch.n), np.diff(ch.Lp))
    L = sp.csc_matrix((ch.Lx, (ch.Li, cols)), shape=(ch.n, ch.n)).toarray()
    o = ch.order
    assert np.max(np.abs(L @ L.T - dense[np.ix_(o, o)])) <= 1e-10 * np.max(np.abs(dense))
    assert ch.updates == 6 * len(removed) + 6 * 2


def test_downdate_to_an_indefinite_matrix_is_refused() -> None:
    A, dofs, blocks = _bond_matrix()
    ch = UpdatableCholesky(A)
    # removing twice a block of A leaves A − K_b, indefinite (K_b's eigenvalues exceed the identity's 1)
    with pytest.raises(NotPositiveDefinite):
        ch.update(dofs[0], -2.0 * blocks[0] - 2.0 * np.eye(12))
