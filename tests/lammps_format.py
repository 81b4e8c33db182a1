"""A reader of the LAMMPS data-file format (LAMMPS manual, `read_data`), written from the manual and
not from `engine.export`'s writer, for the tests that read the export back (tests/export/,
tests/service/test_export.py). tests/ is on the path through tests/conftest.py."""

from __future__ import annotations

from typing import Any

import numpy as np


def parse_lammps(text: str) -> dict[str, Any]:
    """A parser of the data-file format (LAMMPS manual, read_data): header counts and box, then the
    Atoms (hybrid sphere bond: id type x y z diameter density molecule) and Bonds sections."""
    lines = [ln.split("#")[0].strip() for ln in text.splitlines()[1:]]
    out: dict[str, Any] = {"box": {}}
    i = 0
    while i < len(lines):
        ln = lines[i]
        w = ln.split()
        if ln.endswith(("atoms", "bonds", "atom types", "bond types")):
            out[ln.split(None, 1)[1]] = int(w[0])
        elif len(w) == 4 and w[2].endswith("lo"):
            out["box"][w[2][0]] = (float(w[0]), float(w[1]))
        elif ln in ("Atoms", "Bonds"):
            count = out["atoms" if ln == "Atoms" else "bonds"]
            rows = [r.split() for r in lines[i + 2:i + 2 + count]]
            out[ln] = np.array(rows, float)
            i += 1 + count
        i += 1
    return out
