"""The particle states of a run (engine.snapshots, /states in the result file) and their export
(engine.export: VTU read back with meshio, the LAMMPS data file parsed back). No service: the
engine in this process, on a 300-particle bulk cell (seconds once the kernels are compiled)."""

from __future__ import annotations

import copy
import os
import re
import subprocess
import sys
from pathlib import Path
from typing import Any

import h5py
import meshio
import numpy as np
import pytest
from lammps_format import parse_lammps

import engine
from engine.export import ExportError, lammps_data, read_state, write_lammps, write_vtu
from engine.snapshots import affine_positions

BULK: dict[str, Any] = {
    "name": "export bulk", "geometry": {"type": "bulk", "box_aspect": [3, 1, 1]},
    "tablet": {"young_modulus": 1.0e11, "poisson_ratio": 0.2, "strength": 1.0e9},
    "loading": {"directions": ["axial"], "max_strain": None, "lateral": "fixed"},
    "discretization": {"particles": 300, "seed": 1},
    # 10: this cell breaks ~40 bonds before failure is complete, so it has an init state
    "solver": {"init_broken_bonds": 10},
}


def spec(mode: str, max_strain: float | None = None, **solver: Any) -> dict[str, Any]:
    s = copy.deepcopy(BULK)
    s["solver"].update(mode=mode, **solver)
    s["loading"]["max_strain"] = max_strain
    return s


def fluctuation(state: dict[str, Any], X: np.ndarray) -> np.ndarray:
    """x - (I + ε) X [m] under the state's axial strain (minimum image, mean removed)."""
    d = state["position"] - affine_positions(X, np.array([state["strain"], 0, 0, 0, 0, 0]))
    d -= np.round(d / state["box"]) * state["box"]
    return d - d.mean(axis=0)


@pytest.fixture(scope="module")
def failure_run(tmp_path_factory: pytest.TempPathFactory) -> tuple[Any, Path]:
    r = engine.run(spec("full"))
    path = tmp_path_factory.mktemp("states") / "r.h5"
    r.write_hdf5(path)
    return r, path


def test_the_derived_positions_are_the_kernels(failure_run: Any) -> None:
    """Below the first break the static solve, the implicit route (both derive x = (I + ε) X + w r0
    from their fluctuation dofs) and the explicit route (the kernel's own centres) reach one state."""
    states = {m: engine.run(spec(m, 2e-4)).states["axial"]["final"] for m in ("moduli", "implicit", "full")}
    X = failure_run[0].particles["position"]
    w = {m: fluctuation(s, X) for m, s in states.items()}
    scale = np.linalg.norm(w["moduli"])
    assert scale > 0
    # one linear network, one kinematics: agreement to the solvers' round-off (measured 3e-11)
    assert np.linalg.norm(w["implicit"] - w["moduli"]) / scale < 1e-6
    # the explicit state is a dynamic relaxation to Eq 8's kinetic-energy tolerance, not an exact
    # equilibrium (measured 6.3 % at this cell); a wrong dof, sign or length unit is off by O(1)
    assert np.linalg.norm(w["full"] - w["moduli"]) / scale < 0.15
    for s in states.values():
        assert s["strain"] == 2e-4 and s["box"] == pytest.approx(failure_run[0].box * [1 + 2e-4, 1, 1], rel=1e-12)


@pytest.mark.parametrize("mode", ["full", "implicit", "sequential_linear"])
def test_the_states_are_the_curves_init_peak_and_end(mode: str, failure_run: Any) -> None:
    r = failure_run[0] if mode == "full" else engine.run(spec(mode))
    c = r.curves["axial"]
    s = r.summary
    broken = c["broken_interface"] + c["broken_tablet"] + c["broken_mixed"]
    states = r.states["axial"]
    assert set(states) == {"init", "peak", "final"}
    peak, init, final = states["peak"], states["init"], states["final"]
    assert peak["record"] == int(np.argmax(c["stress"][:, 0]))
    assert peak["strain"] == s["strain_at_max"] and peak["stress"][0] == s["sigma_max"]
    assert init["record"] == int(np.argmax(broken >= 10))
    assert final["record"] == len(c["strain"]) - 1 and final["strain"] == c["strain"][-1]
    for st in states.values():
        k = st["record"]
        assert st["strain"] == c["strain"][k]
        np.testing.assert_array_equal(st["stress"], c["stress"][k])
        assert int(st["broken"].sum()) == broken[k]
        assert st["position"].shape == r.particles["position"].shape
        assert st["box"] == pytest.approx(r.box * [1 + st["strain"], 1, 1], rel=1e-12)  # lateral 'fixed'
    assert int(final["broken"].sum()) == sum(s["broken_bonds"].values())


def test_a_resumed_run_keeps_the_states_it_had(failure_run: Any) -> None:
    """The explicit route checkpoints its state capture: a run stopped after a checkpoint and
    resumed gives the uninterrupted run's states, bit for bit."""

    class Stop(Exception):
        pass

    class Checkpoint:
        interval_s = 0.05
        state: dict[str, Any] | None = None

        def __init__(self, stop_after: int) -> None:
            self.saves, self.stop_after = 0, stop_after

        def load(self) -> dict[str, Any] | None:
            return copy.deepcopy(self.state)

        def save(self, state: dict[str, Any]) -> None:
            self.state = copy.deepcopy(state)
            self.saves += 1
            if self.saves >= self.stop_after:
                raise Stop

    ck = Checkpoint(stop_after=3)
    with pytest.raises(Stop):
        engine.run(spec("full"), checkpoint=ck)
    assert any(k.startswith("axial.capture::") for k in ck.state)
    ck.stop_after = 10**9
    resumed = engine.run(spec("full"), checkpoint=ck)
    assert resumed.summary["resumed_from_checkpoint"] is True
    ref = failure_run[0].states["axial"]
    for name, st in resumed.states["axial"].items():
        for key in ("position", "box", "broken", "stress"):
            np.testing.assert_array_equal(st[key], ref[name][key])
        assert (st["strain"], st["record"]) == (ref[name]["strain"], ref[name]["record"])


def test_the_file_holds_the_states(failure_run: Any) -> None:
    r, path = failure_run
    n, nb = len(r.particles["radius"]), len(r.bonds["pairs"])
    with h5py.File(path) as f:
        assert f["cell/box"].shape == (3,)
        np.testing.assert_array_equal(f["cell/box"][()], r.box)
        g = f["states/axial"]
        assert g["broken_at_strain"].shape == (nb,)
        np.testing.assert_array_equal(g["broken_at_strain"][()], r.bonds["broken_at_strain"])
        for name in ("init", "peak", "final"):
            s = g[name]
            assert (s["position"].shape, s["box"].shape, s["broken"].shape) == ((n, 3), (3,), (nb,))
            assert s.attrs["stress"].shape == (6,) and s.attrs["broken_bonds"] == s["broken"][()].sum()
            np.testing.assert_array_equal(s["position"][()], r.states["axial"][name]["position"])


def test_vtu_read_back(failure_run: Any, tmp_path: Path) -> None:
    r, path = failure_run
    n, nb = len(r.particles["radius"]), len(r.bonds["pairs"])
    with h5py.File(path) as f:  # what the VTU must say, from the result file itself
        h5 = {"phase": f["particles/phase"][()], "bond_phase": f["bonds/phase"][()],
              "at": f["states/axial/broken_at_strain"][()], "bonds_at": f["bonds/broken_at_strain"][()],
              "broken": {s: f[f"states/axial/{s}/broken"][()] for s in ("init", "peak", "final")}}
    assert np.isnan(h5["at"]).any() and not np.isnan(h5["at"]).all()  # some bonds broke, not all
    for state in ("reference", "init", "peak", "final"):
        st = read_state(path, "axial", state)
        mesh = meshio.read(write_vtu(st, tmp_path / f"{state}.vtu"))
        kind = mesh.point_data["kind"]
        assert int(np.sum(kind == 0)) == n and int(np.sum(kind == 2)) == 8
        np.testing.assert_allclose(mesh.points[:n], np.mod(st.position, st.box), rtol=1e-12)
        np.testing.assert_array_equal(mesh.point_data["radius"][:n], r.particles["radius"])
        np.testing.assert_array_equal(mesh.point_data["particle_id"][:n], np.arange(n))
        lines = mesh.cells_dict["line"]
        assert lines.shape == (nb, 2) and mesh.cells_dict["hexahedron"].shape == (1, 8)
        broken = mesh.cell_data_dict["broken"]["line"]
        assert int(broken.sum()) == int(st.broken.sum())
        # the axial run's strain of each break, value for value (NaN where intact), in every state
        at = mesh.cell_data_dict["broken_at_strain"]["line"]
        np.testing.assert_array_equal(at, h5["at"])
        np.testing.assert_array_equal(at, h5["bonds_at"])  # axial is the run /bonds keeps
        np.testing.assert_array_equal(mesh.cell_data_dict["phase"]["line"], h5["bond_phase"])
        np.testing.assert_array_equal(broken, h5["broken"][state] if state != "reference" else np.zeros(nb, bool))
        # each particle's phase; an image point has its particle's, the cell's corners -1
        phase, pid = mesh.point_data["phase"], mesh.point_data["particle_id"]
        np.testing.assert_array_equal(phase[:n], h5["phase"])
        np.testing.assert_array_equal(phase[kind == 1], h5["phase"][pid[kind == 1]])
        assert np.all(phase[kind == 2] == -1)
        # every bond is drawn to the minimum image: shorter than half the cell along each axis
        seg = mesh.points[lines[:, 1]] - mesh.points[lines[:, 0]]
        assert np.all(np.abs(seg) <= 0.5 * st.box + 1e-15)
        # and as long as the bond it draws (the image point is the far particle, shifted by a cell)
        far = mesh.point_data["particle_id"][lines[:, 1]]
        np.testing.assert_array_equal(far, r.bonds["pairs"][:, 1])
        assert mesh.cell_data_dict["periodic"]["line"].sum() == np.sum(kind == 1) > 0
        bbs = mesh.point_data["broken_bonds"][:n]
        assert int(bbs.sum()) == 2 * int(st.broken.sum())
    final = meshio.read(tmp_path / "final.vtu")
    assert int(final.cell_data_dict["broken"]["line"].sum()) == sum(r.summary["broken_bonds"].values())
    assert int(meshio.read(tmp_path / "reference.vtu").cell_data_dict["broken"]["line"].sum()) == 0


def test_vtu_phases_are_the_results_on_a_two_phase_cell(tmp_path: Path) -> None:
    """The bulk cell above is one phase: on a brick-and-mortar cell (tablets and interface; the
    moduli route, seconds) each VTU point and line carries the phase the result file holds."""
    s = {"name": "export rve", "geometry": {"type": "brick_and_mortar", "aspect_ratio": 6, "overlap_ratio": 0.5,
                                            "tablet_fraction": 0.75, "thickness_layers": 3},
         "interface": {"young_modulus": 2e9, "poisson_ratio": 0.2, "strength": 50e6},
         "loading": {"directions": ["axial"], "max_strain": None},
         "discretization": {"particles": 600, "seed": 1}, "solver": {"mode": "moduli"}}
    path = engine.run(s).write_hdf5(tmp_path / "rve.h5")
    with h5py.File(path) as f:
        phase, bond_phase = f["particles/phase"][()], f["bonds/phase"][()]
    assert set(np.unique(phase)) == {0, 1} and set(np.unique(bond_phase)) == {0, 1, 2}
    for state in ("reference", "final"):
        mesh = meshio.read(write_vtu(read_state(path, "axial", state), tmp_path / f"{state}.vtu"))
        kind, pid = mesh.point_data["kind"], mesh.point_data["particle_id"]
        n = int(np.sum(kind == 0))
        assert n == len(phase)
        np.testing.assert_array_equal(mesh.point_data["phase"][:n], phase)
        np.testing.assert_array_equal(mesh.point_data["phase"][kind == 1], phase[pid[kind == 1]])
        np.testing.assert_array_equal(mesh.cell_data_dict["phase"]["line"], bond_phase)


def test_lammps_data_parsed_back(failure_run: Any, tmp_path: Path) -> None:
    r, path = failure_run
    st = read_state(path, "axial", "peak")
    text = write_lammps(st, tmp_path / "peak.data").read_text()
    assert text.splitlines()[-1] and "Atoms # hybrid sphere bond" in text
    d = parse_lammps(text)
    n, nb = len(r.particles["radius"]), len(r.bonds["pairs"])
    assert (d["atoms"], d["bonds"], d["atom types"], d["bond types"]) == (n, nb, 2, 2)
    for a, name in enumerate("xyz"):
        # 12 significant digits in the file
        assert d["box"][name][0] == 0 and d["box"][name][1] == pytest.approx(st.box[a], rel=1e-11)
    atoms, bonds = d["Atoms"], d["Bonds"]
    np.testing.assert_array_equal(atoms[:, 0], np.arange(1, n + 1))
    np.testing.assert_allclose(atoms[:, 2:5], np.mod(st.position, st.box), rtol=1e-11, atol=1e-11 * st.box.max())
    assert np.all((atoms[:, 2:5] >= 0) & (atoms[:, 2:5] <= st.box))
    np.testing.assert_allclose(atoms[:, 5], 2 * r.particles["radius"], rtol=1e-11)
    assert np.all(atoms[:, 6] == r.spec["solver"]["particle_density"])
    np.testing.assert_array_equal(bonds[:, 2:4] - 1, r.bonds["pairs"])
    assert int(np.sum(bonds[:, 1] == 2)) == int(st.broken.sum()) == int(r.states["axial"]["peak"]["broken"].sum())
    assert lammps_data(st) == lammps_data(read_state(path, None, "peak"))  # None: the first loaded direction


LMP = Path(sys.executable).parent / "lmp"  # the `peer` extra's LAMMPS (pip install -e '.[peer]')


@pytest.mark.skipif(not LMP.exists(), reason="LAMMPS is not installed (the peer extra: pip install -e '.[peer]')")
def test_lammps_itself_reads_the_data_file(failure_run: Any, tmp_path: Path) -> None:
    """LAMMPS' own read_data: atoms, bonds, the cell, the per-atom mass from diameter and density,
    and the broken bonds as bond type 2."""
    r, path = failure_run
    st = read_state(path, "axial", "peak")
    data = write_lammps(st, tmp_path / "peak.data")
    (tmp_path / "in.check").write_text(
        "units si\natom_style hybrid sphere bond\nboundary p p p\n"
        f"read_data {data}\n"
        'print "READ $(atoms) $(bonds) $(lx:%.15g) $(ly:%.15g) $(lz:%.15g) $(mass[1]:%.15g)"\n'
        "delete_bonds all bond 2 remove\n"
        'print "INTACT $(bonds)"\n')
    out = subprocess.run([str(LMP), "-in", "in.check", "-log", "none", "-echo", "none"], cwd=tmp_path,
                         capture_output=True, text=True, timeout=120, env=dict(os.environ, OMP_NUM_THREADS="1"))
    assert out.returncode == 0, out.stdout + out.stderr
    read = re.search(r"^READ (.*)$", out.stdout, re.M).group(1).split()
    intact = int(re.search(r"^INTACT (\d+)$", out.stdout, re.M).group(1))
    n, nb = len(r.particles["radius"]), len(r.bonds["pairs"])
    assert (int(read[0]), int(read[1])) == (n, nb)
    # the box and the diameters go through 12 significant digits in the file
    np.testing.assert_allclose([float(v) for v in read[2:5]], st.box, rtol=1e-11)
    rho = r.spec["solver"]["particle_density"]
    assert float(read[5]) == pytest.approx(rho * 4 / 3 * np.pi * r.particles["radius"][0] ** 3, rel=1e-10)
    assert nb - intact == int(st.broken.sum()) > 0


def test_absent_states_and_directions_are_named(failure_run: Any, tmp_path: Path) -> None:
    _, path = failure_run
    with pytest.raises(ExportError, match="direction 'transverse' was not loaded; loaded: axial"):
        read_state(path, "transverse", "final")
    with pytest.raises(ExportError, match="state must be one of"):
        read_state(path, "axial", "middle")
    assert read_state(path, "axial", "initial").state == "reference"
    moduli = engine.run(spec("moduli", 1e-4))
    moduli.write_hdf5(tmp_path / "m.h5")
    assert set(moduli.states["axial"]) == {"peak", "final"}  # no bond breaks: no init state
    with pytest.raises(ExportError, match="state 'init' does not exist in direction 'axial'"):
        read_state(tmp_path / "m.h5", "axial", "init")


def test_each_loaded_direction_has_its_own_states(tmp_path: Path) -> None:
    s = spec("implicit")
    s["loading"]["directions"] = ["axial", "transverse"]
    r = engine.run(s)
    path = r.write_hdf5(tmp_path / "two.h5")
    with h5py.File(path) as f:
        assert sorted(f["states"]) == ["axial", "transverse"]
        for d, col, key in (("axial", 0, "broken_at_strain"), ("transverse", 1, "broken_at_strain_transverse")):
            np.testing.assert_array_equal(f[f"states/{d}/broken_at_strain"][()], f[f"bonds/{key}"][()])
            peak = f[f"states/{d}/peak"]
            assert peak.attrs["stress"][col] == r.summary["directions"][d]["sigma_max"]
            stretch = np.ones(3)
            stretch[col] += peak.attrs["strain"]
            np.testing.assert_allclose(peak["box"][()], r.box * stretch, rtol=1e-12)  # the loaded axis only
    st = read_state(path, "transverse", "final")
    mesh = meshio.read(write_vtu(st, tmp_path / "t.vtu"))
    np.testing.assert_array_equal(mesh.cell_data_dict["broken_at_strain"]["line"],
                                  r.bonds["broken_at_strain_transverse"])
    assert int(mesh.cell_data_dict["broken"]["line"].sum()) == sum(
        r.summary["directions"]["transverse"]["broken_bonds"].values())
