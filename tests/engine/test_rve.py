"""engine.rve: the brick-and-mortar cell of Fig. 5 carved from a packing (small n)."""

from __future__ import annotations

import numpy as np
import pytest

from engine.rve import RVEError, build_rve, interface_thickness_diameters, min_particles_for_interface, rve_sizing

GEOM = {"type": "brick_and_mortar", "aspect_ratio": 10.0, "overlap_ratio": 0.3, "tablet_fraction": 0.6,
        "thickness_layers": 3}
N = 3000


@pytest.fixture(scope="module")
def rve(tmp_path_factory):
    return build_rve(GEOM, N, seed=1, cache_dir=tmp_path_factory.mktemp("packings"))


def test_sizing_formula_matches_the_paper_resolution_note():
    # PHYSICS.md: 20,000 particles, D = 0.65, 4 layers, φ = 0.9 (ρ = 14): interface ≈ 1.3 diameters.
    assert interface_thickness_diameters(14, 0.9, 4, 20000) == pytest.approx(1.3, abs=0.05)
    n_min = min_particles_for_interface(14, 0.9, 4)
    assert interface_thickness_diameters(14, 0.9, 4, n_min) == pytest.approx(1.0, abs=0.02)  # gaps ~1%


def test_cell_shape_and_particle_count(rve):
    g = rve.geometry
    assert g["L"] / g["t"] == pytest.approx(10.0, rel=1e-9)  # ρ = L/t exactly (box aspect)
    assert g["t"] / (g["t"] + g["t_i"]) == pytest.approx(0.6, rel=1e-9)
    assert g["L0"] == pytest.approx(0.3 * g["L"])
    assert rve.box[1] == pytest.approx(2 * (g["t"] + g["t_i"]))
    assert rve.box[2] / g["mean_diameter"] == pytest.approx(3.0, rel=0.02)  # thickness_layers
    # the gap estimate of rve_sizing is a continuum average: within 3% at 3,000 particles
    assert len(rve.radius) == pytest.approx(N, rel=0.03)
    size = rve_sizing(10, 0.6, 3, N, overlap_ratio=0.3)
    assert rve.stats["interface_thickness_diameters"] == pytest.approx(size.interface_thickness_d, rel=0.02)


def test_phases_geometrically_right(rve):
    g = rve.geometry
    y = rve.position[:, 1]
    t, ti = g["t"], g["t_i"]
    in_tablet = (y < t) | ((y >= t + ti) & (y < 2 * t + ti))
    assert np.array_equal(rve.particle_phase == 0, in_tablet)
    pa, pb = rve.particle_phase[rve.pairs[:, 0]], rve.particle_phase[rve.pairs[:, 1]]
    expected = np.where(pa == pb, pa, 2)
    assert np.array_equal(rve.bond_phase, expected)
    s = rve.stats
    assert s["bonds_tablet"] + s["bonds_interface"] + s["bonds_mixed"] == len(rve.pairs) == s["bonds"]
    assert min(s["bonds_tablet"], s["bonds_interface"], s["bonds_mixed"]) > 0
    assert set(np.unique(rve.particle_phase)) == {0, 1}


def test_gaps_are_empty_and_no_bond_crosses_them(rve):
    g = rve.geometry
    L, t, ti = g["L"], g["t"], g["t_i"]
    y = rve.position[:, 1]
    row = np.where(y < t, 0, np.where((y >= t + ti) & (y < 2 * t + ti), 1, -1))
    centre = np.where(row == 1, g["x_gap_B"], g["x_gap_A"])
    dx = rve.position[:, 0] - centre
    dx -= L * np.rint(dx / L)
    tab = row >= 0
    # no tablet sphere intersects its row's gap slab
    assert np.all(np.abs(dx[tab]) >= 0.5 * g["gap_width"] + rve.radius[tab])
    # no bond joins the two tablet ends across a gap: same row, x on both sides of the gap centre
    i, j = rve.pairs[:, 0], rve.pairs[:, 1]
    bx = rve.position[j, 0] - rve.position[i, 0]
    bx -= L * np.rint(bx / L)
    near = np.abs(dx[i]) < 0.25 * L
    crossing = tab[i] & (row[i] == row[j]) & near & (np.sign(dx[i]) != np.sign(dx[i] + bx))
    assert not crossing.any()
    assert rve.stats["bonds_across_gaps_removed"] == 0  # the carving alone leaves none
    # the gaps are offset by the overlap k L
    assert g["x_gap_B"] - g["x_gap_A"] == pytest.approx(0.3 * L)


def test_tablet_fraction_from_particle_counts(rve):
    # Counting centres in the bands is unbiased for a homogeneous packing; the std of a count
    # fraction over ~3,000 particles is ≈ √(φ(1-φ)/n) ≈ 0.009, plus layering at the band edges:
    # 0.03 is ~3σ.
    assert rve.geometry["tablet_fraction_uncut"] == pytest.approx(0.6, abs=0.03)
    # carving removes tablet particles only, so the carved fraction is lower
    assert rve.geometry["tablet_fraction_measured"] < rve.geometry["tablet_fraction_uncut"]


def test_bonds_are_a_subset_of_the_packing_bonds(rve):
    d = rve.position[rve.pairs[:, 1]] - rve.position[rve.pairs[:, 0]]
    d -= rve.box * np.rint(d / rve.box)
    length = np.sqrt((d**2).sum(1))
    assert np.all(length <= 1.075 * (rve.radius[rve.pairs[:, 0]] + rve.radius[rve.pairs[:, 1]]) * (1 + 1e-12))
    assert np.all(rve.pairs[:, 0] < rve.pairs[:, 1])


def test_too_thin_interface_rejected():
    with pytest.raises(RVEError, match="interface"):
        build_rve({"aspect_ratio": 14, "overlap_ratio": 0.25, "tablet_fraction": 0.9, "thickness_layers": 4},
                  2000, seed=1)


def test_accepts_the_spec_model(tmp_path):
    from engine.spec import validate_spec

    spec = validate_spec({"name": "x", "geometry": {"aspect_ratio": 8, "overlap_ratio": 0.5,
                                                    "tablet_fraction": 0.5, "thickness_layers": 3},
                          "discretization": {"particles": 1500}})
    r = build_rve(spec.geometry, spec.discretization.particles, seed=spec.discretization.seed,
                  cache_dir=tmp_path)
    assert len(r.radius) == pytest.approx(1500, rel=0.05)


def test_fixed_end_gap_is_a_fraction_of_the_tablet_thickness(tmp_path):
    """`geometry.end_gap_width` = g fixes the gap at g t at every resolution (instead of one diameter):
    the carved slab is g t wide to the float (the builder sets it from the measured t), no tablet
    particle's sphere reaches into it, and in diameters it scales with the resolution as g t/d̄."""
    g_t = 0.5
    r = build_rve({**GEOM, "end_gap_width": g_t}, N, seed=1, cache_dir=tmp_path)
    g = r.geometry
    assert g["gap_width"] == pytest.approx(g_t * g["t"], rel=1e-12)
    assert r.stats["end_gap_width_diameters"] == pytest.approx(g_t * g["t"] / g["mean_diameter"], rel=1e-12)
    y, x = r.position[:, 1], r.position[:, 0]
    t, ti, L = g["t"], g["t_i"], g["L"]
    row = np.where(y < t, 0, np.where((y >= t + ti) & (y < 2 * t + ti), 1, -1))
    centre = np.where(row == 1, g["x_gap_B"], g["x_gap_A"])
    dx = (x - centre + 0.5 * L) % L - 0.5 * L
    tab = row >= 0
    assert (np.abs(dx[tab]) >= 0.5 * g["gap_width"] + r.radius[tab]).all()
    # the default is one mean diameter; the fixed gap here is wider, so more particles are carved
    default = build_rve(GEOM, N, seed=1, cache_dir=tmp_path)
    assert default.stats["end_gap_width_diameters"] == pytest.approx(1.0, rel=0.02)
    assert r.stats["end_gap_width_diameters"] > 1.5 * default.stats["end_gap_width_diameters"]
