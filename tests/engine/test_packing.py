"""engine.packing: Sec. 2.4 generator at small n (the 20,000-particle numbers are in
docs/benchmarks.md, from bench/packing_speed.py)."""

from __future__ import annotations

import numpy as np
import pytest

from engine.packing import Packing, PackingError, make_packing


def brute_force_bonds(pos, radius, box, kappa):
    """Slow reference for Eq 10: all pairs i < j with minimum-image |l_ij| <= κ(R_i + R_j)."""
    d = pos[None, :, :] - pos[:, None, :]
    d -= box * np.rint(d / box)
    dist = np.sqrt((d**2).sum(-1))
    ok = dist <= kappa * (radius[:, None] + radius[None, :])
    i, j = np.nonzero(np.triu(ok, k=1))
    return np.stack([i, j], axis=1)


@pytest.fixture(scope="module")
def small(tmp_path_factory):
    cache = tmp_path_factory.mktemp("packings")
    return [make_packing(600, seed=s, cache_dir=cache) for s in (1, 2, 3)], cache


def test_density_and_bond_coordination(small):
    packings, _ = small
    for p in packings:
        assert isinstance(p, Packing)
        vol = (4.0 / 3.0 * np.pi * p.radius**3).sum() / np.prod(p.box)
        assert vol == pytest.approx(0.65, abs=1e-9)  # the affine step lands D exactly
        assert p.stats["D"] == pytest.approx(vol, rel=1e-12)
        assert p.stats["Z_b"] == pytest.approx(2 * len(p.pairs) / len(p.radius))
        assert p.stats["Z_b_D"] == pytest.approx(p.stats["Z_b"] * p.stats["D"])
        # single packings of 600 particles: seed-to-seed std of Z_b ≈ 0.04 (bench table), so each
        # lies within the paper's 6.65 ± 0.15 target band; Z at D = 0.5 is a weak target (3.58).
        assert 6.50 < p.stats["Z_b"] < 6.80
        assert 3.2 < p.stats["Z"] < 4.0
    mean_zb = np.mean([p.stats["Z_b"] for p in packings])
    assert mean_zb == pytest.approx(6.65, abs=0.10)  # mean of 3: std/√3 ≈ 0.025, bias ≲ 0.03


def test_bonds_are_exactly_eq10_minimum_image(small):
    packings, _ = small
    for p in packings:
        ref = brute_force_bonds(p.position, p.radius, p.box, p.stats["kappa"])
        assert p.pairs.dtype == np.int64 and p.pairs.shape[1] == 2
        assert np.array_equal(p.pairs, ref)  # same pairs, same (i, j)-sorted order
        assert np.all(p.pairs[:, 0] < p.pairs[:, 1])
        assert len(np.unique(p.pairs, axis=0)) == len(p.pairs)  # no duplicate pairs


def test_positions_wrapped_and_radii_dispersion(small):
    p = small[0][0]
    assert np.all(p.position >= 0) and np.all(p.position < p.box)
    r = p.radius / 1e-6
    assert r.min() >= 0.95 - 1e-12 and r.max() <= 1.05 + 1e-12  # uniform in [R(1-δ), R(1+δ)]
    assert r.mean() == pytest.approx(1.0, abs=0.01)  # 600 draws: std of the mean 0.029/√600 ≈ 0.0012


def test_deterministic_for_a_seed(tmp_path):
    a = make_packing(300, seed=7, use_cache=False)
    b = make_packing(300, seed=7, use_cache=False)
    c = make_packing(300, seed=8, use_cache=False)
    for name in ("position", "radius", "box", "pairs"):
        assert np.array_equal(getattr(a, name), getattr(b, name))
    assert not np.array_equal(a.position, c.position)


def test_cache_hit_returns_identical_arrays(small):
    packings, cache = small
    again = make_packing(600, seed=1, cache_dir=cache)
    assert packings[0].stats["cache"] == "miss" and again.stats["cache"] == "hit"
    for name in ("position", "radius", "box", "pairs"):
        assert np.array_equal(getattr(again, name), getattr(packings[0], name))
    assert len(list(cache.glob("packing-*.npz"))) == 3
    # the particle size is not a defining parameter: the same file serves every mean radius
    big = make_packing(600, seed=1, cache_dir=cache, mean_radius=2e-3)
    assert big.stats["cache"] == "hit"
    assert np.allclose(big.position, packings[0].position * 2e3, rtol=1e-15, atol=0)
    other = make_packing(600, seed=1, cache_dir=cache, kappa=1.1)
    assert other.stats["cache"] == "miss" and len(other.pairs) > len(packings[0].pairs)


@pytest.mark.parametrize("aspect", [(10, 1, 1), (40, 8, 3), (1, 2, 3)])
def test_any_aspect_ratio(aspect, tmp_path):
    p = make_packing(800, seed=1, box_aspect=aspect, cache_dir=tmp_path)
    ratio = p.box / p.box[0] * aspect[0]
    assert np.allclose(ratio, aspect, rtol=1e-12)
    assert p.stats["D"] == pytest.approx(0.65, abs=1e-9)
    assert 6.45 < p.stats["Z_b"] < 6.85  # 800 particles, thin boxes: a little wider than the cube band
    assert np.array_equal(p.pairs, brute_force_bonds(p.position, p.radius, p.box, 1.075))


def test_too_thin_box_is_a_clear_error():
    with pytest.raises(PackingError, match="too thin"):
        make_packing(200, seed=1, box_aspect=(100, 1, 1), use_cache=False)


def test_damaged_cache_file_is_regenerated(tmp_path):
    a = make_packing(200, seed=3, cache_dir=tmp_path)
    (f,) = tmp_path.glob("packing-*.npz")
    f.write_bytes(b"not an npz")
    b = make_packing(200, seed=3, cache_dir=tmp_path)
    assert b.stats["cache"] == "miss" and np.array_equal(a.pairs, b.pairs)
    assert make_packing(200, seed=3, cache_dir=tmp_path).stats["cache"] == "hit"
