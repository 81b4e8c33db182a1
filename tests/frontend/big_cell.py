"""A result file with many particles for the deformed-cell rendering test, written with the engine's
own result writer (`engine.results_io.write_result`, the one a worker's run uses), in place of a
finished job's result so that the real API path serves it (`GET /jobs/{id}/states/...`).

The positions are synthetic (an engine run at 80,000 particles takes far too long for a browser
test): uniform in a 400 × 60 × 3 µm brick-and-mortar cell of 3 z-layers (about the packing density
of the real cell), radii 0.45-0.55 µm, a quarter of the particles interface, one bond per particle
to the next, 5 % of the bonds broken at Σ_max and 10 % at the end. Rendering cost depends on the
number of points, their size on screen and the number of traces, not on where the points are.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

BOX = np.array([400e-6, 60e-6, 3e-6])  # [m]
LAYERS = 3


def write_big_result(path: Path, n: int, seed: int = 7) -> dict[str, int]:
    """Write the file; returns counts the test checks against what the API serves."""
    from engine.results_io import write_result  # light: numpy, h5py

    rng = np.random.default_rng(seed)
    position = rng.random((n, 3)) * BOX
    radius = 0.45e-6 + 0.1e-6 * rng.random(n)
    phase = (rng.random(n) < 0.25).astype(np.int8)
    pairs = np.stack([np.arange(n), (np.arange(n) + 1) % n], axis=1)
    at = np.full(n, np.nan)
    order = rng.permutation(n)
    at[order[: n // 20]] = 0.002  # broken before the peak
    at[order[n // 20: n // 10]] = 0.004  # between the peak and the end
    strain = np.linspace(0.0, 0.005, 50)
    stress = np.zeros((50, 6))
    stress[:, 0] = 1e11 * strain * np.exp(-((strain / 0.003) ** 4))
    peak = int(np.argmax(stress[:, 0]))

    def state(eps: float, record: int) -> dict[str, object]:
        box = BOX * np.array([1 + eps, 1.0, 1.0])
        return {"position": position * np.array([1 + eps, 1.0, 1.0]), "box": box, "broken": at <= eps,
                "strain": eps, "stress": stress[record], "record": record}

    spec = {"name": "80,000 synthetic particles", "geometry": {"type": "brick_and_mortar", "thickness_layers": LAYERS},
            "loading": {"directions": ["axial"], "max_strain": 0.005}, "discretization": {"particles": n, "seed": seed}}
    write_result(path, spec=spec, summary={"particles": n, "bonds": n, "sigma_max": float(stress[peak, 0])},
                 curves={"axial": {"strain": strain, "stress": stress, "broken_interface": np.zeros(50, int),
                                   "broken_tablet": np.zeros(50, int), "broken_mixed": np.zeros(50, int),
                                   "kinetic_energy": np.zeros(50)}},
                 particles={"position": position, "radius": radius, "phase": phase,
                            "broken_bonds": np.zeros(n, np.int32)},
                 bonds={"pairs": pairs, "phase": np.zeros(n, np.int8), "broken_at_strain": at},
                 status="succeeded", engine_version="0.1.0", box=BOX,
                 states={"axial": {"peak": state(float(strain[peak]), peak), "final": state(0.005, 49)}})
    return {"n": n, "broken_at_peak": int(np.count_nonzero(at <= strain[peak]))}
