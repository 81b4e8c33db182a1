"""The cell-list contact search finds exactly the pairs an all-pairs minimum-image search finds.

Thin periodic cells (fewer than 3 cells through one axis, as the RVE's 3-4 particle layers through z)
are searched with that axis one cell wide; the set of pairs must not change. Exact set equality: the
search is a filter on the same distance test, no tolerance is involved.
"""

import numpy as np
import pytest

from engine.neighbors import contact_candidates, pair_keys


def _all_pairs(x, r, box, skin, bonded_keys):
    n = len(x)
    i, j = np.triu_indices(n, 1)
    d = x[j] - x[i]
    d -= box * np.round(d / box)
    close = np.einsum("ij,ij->i", d, d) < (r[i] + r[j] + skin) ** 2
    keys = i[close] * n + j[close]
    keys = keys[~np.isin(keys, bonded_keys)]
    return np.sort(keys)


@pytest.mark.parametrize("box", [(12.0, 12.0, 12.0), (40.0, 16.0, 3.2), (30.0, 4.5, 5.0), (9.0, 9.0, 2.5)])
def test_cell_search_equals_all_pairs(box):
    rng = np.random.default_rng(7)
    box = np.array(box)
    n = int(np.prod(box) * 0.9)
    x = rng.random((n, 3)) * box
    r = rng.uniform(0.45, 0.55, n)
    i, j = np.triu_indices(n, 1)
    bonded = pair_keys(np.stack([i, j], 1)[rng.random(len(i)) < 0.002], n)
    skin = 0.1
    got = contact_candidates(x, r, box, skin, bonded)
    assert np.all(got[:, 0] < got[:, 1])
    keys = got[:, 0] * n + got[:, 1]
    assert np.array_equal(keys, np.sort(keys))
    want = _all_pairs(x, r, box, skin, bonded)
    assert len(want) > n  # the scene has contacts to find
    assert np.array_equal(keys, want)
