"""Particle -> bond adjacency in CSR form, for the gather of per-bond forces without shared writes.

Entry e of particle p's row encodes (bond b, side s) as 2 b + s, s = 0 when p is the bond's i and 1
when it is j. Rows are sorted by bond index, so every particle sums its bonds in a fixed order and
the gather is independent of the thread count.
"""

from __future__ import annotations

import numpy as np


def build_csr(pairs: np.ndarray, n: int) -> tuple[np.ndarray, np.ndarray]:
    """(indptr (n+1,), entries (2 nb,)) int64 adjacency of `pairs` (nb, 2)."""
    pairs = np.asarray(pairs, dtype=np.int64)
    nb = len(pairs)
    owner = pairs.reshape(-1)  # bond b: entries 2b (i) and 2b+1 (j)
    code = np.arange(2 * nb, dtype=np.int64)
    order = np.lexsort((code, owner))
    counts = np.bincount(owner, minlength=n)
    indptr = np.zeros(n + 1, dtype=np.int64)
    np.cumsum(counts, out=indptr[1:])
    return indptr, code[order]
