"""Particle export and the job commands of the CLI against the real service: the API (uvicorn),
one Celery worker and a private redis-server, real processes only.

A 300-particle bulk job runs to failure; its result file holds the states (/states), the API
serves them as VTU and LAMMPS data (read back with meshio and a parser of the format), the client
saves them, and `nacrelab jobs | show | cancel | download | --version` work on it.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path

import h5py
import meshio
import numpy as np
import pytest
from harness import PY, ROOT, Service, bulk_spec, free_port, service_on_own_redis, wait_for
from lammps_format import parse_lammps

from nacrelab.client import Client, Job, NotFound

e2e = pytest.mark.e2e


@pytest.fixture(scope="module")
def service(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Service]:
    with service_on_own_redis(tmp_path_factory.mktemp("export")) as svc:
        yield svc


@pytest.fixture(scope="module")
def done(service: Service, tmp_path_factory: pytest.TempPathFactory) -> tuple[Job, Path]:
    """One succeeded job (init state at 10 broken bonds: the cell breaks ~40) and its result file."""
    client = Client(service.base, service.tokens["alice"])
    job = client.submit(bulk_spec(300, seed=61, name="export job", solver={"init_broken_bonds": 10}))
    assert isinstance(job, Job)
    job.wait(progress=False, poll_s=0.2, timeout_s=600)
    assert job.status == "succeeded", (job.record, service.logs())
    return job, job.download(tmp_path_factory.mktemp("result"))


def cli(service: Service, *args: str, token: str | None = None) -> subprocess.CompletedProcess[str]:
    env = dict(os.environ, NACRELAB_URL=service.base, NACRELAB_TOKEN=token or service.tokens["alice"])
    return subprocess.run([PY, "-m", "nacrelab.cli", *args], env=env, capture_output=True, text=True,
                          timeout=600, cwd=ROOT)


@e2e
def test_the_result_holds_the_states(done: tuple[Job, Path]) -> None:
    job, path = done
    s = job.summary
    n, nb = s["particles"], s["bonds"]
    with h5py.File(path) as f:
        assert f["cell/box"].shape == (3,)
        assert list(f["states"]) == ["axial"] and set(f["states/axial"]) == {"broken_at_strain", "init", "peak",
                                                                            "final"}
        for name in ("init", "peak", "final"):
            g = f[f"states/axial/{name}"]
            assert (g["position"].shape, g["box"].shape, g["broken"].shape) == ((n, 3), (3,), (nb,))
        peak, final = f["states/axial/peak"], f["states/axial/final"]
        assert peak.attrs["strain"] == s["strain_at_max"] and peak.attrs["stress"][0] == s["sigma_max"]
        assert final.attrs["broken_bonds"] == sum(s["broken_bonds"].values())
        assert f["states/axial/init"].attrs["broken_bonds"] >= 10


@e2e
def test_vtu_and_lammps_over_rest_and_the_client(service: Service, done: tuple[Job, Path], tmp_path: Path) -> None:
    job, path = done
    s = job.summary
    with h5py.File(path) as f:
        radius = f["particles/radius"][()]
        phase = f["particles/phase"][()]
        broken_at = f["states/axial/broken_at_strain"][()]
        final_box = f["states/axial/final/box"][()]
        peak_broken = int(f["states/axial/peak/broken"][()].sum())
    vtu = job.download_export(tmp_path, format="vtk", direction="axial", state="final")
    assert vtu == tmp_path / f"{job.id}-axial-final.vtu"
    mesh = meshio.read(vtu)
    assert int(np.sum(mesh.point_data["kind"] == 0)) == s["particles"]
    np.testing.assert_array_equal(mesh.point_data["radius"][: s["particles"]], radius)
    np.testing.assert_array_equal(mesh.point_data["phase"][: s["particles"]], phase)
    np.testing.assert_array_equal(mesh.cell_data_dict["broken_at_strain"]["line"], broken_at)  # NaN: intact
    assert len(mesh.cells_dict["line"]) == s["bonds"]
    assert int(mesh.cell_data_dict["broken"]["line"].sum()) == sum(s["broken_bonds"].values())

    data = job.download_export(tmp_path / "peak.data", format="lammps", state="peak").read_text()
    header = dict(reversed(ln.split(None, 1)) for ln in data.splitlines()[2:6])
    assert header == {"atoms": str(s["particles"]), "bonds": str(s["bonds"]), "atom types": "2",
                      "bond types": "2"}
    bonds = data.split("\nBonds\n\n")[1].splitlines()
    assert len(bonds) == s["bonds"] and sum(b.split()[1] == "2" for b in bonds) == peak_broken
    with Client(service.base, service.tokens["alice"]) as c:
        text = c.request("GET", f"/jobs/{job.id}/export.data", params={"state": "final"}).text
        for a, name in enumerate("xyz"):  # the box lines, 12 significant digits
            lo, hi = next(ln for ln in text.splitlines() if ln.endswith(f"{name}lo {name}hi")).split()[:2]
            assert float(lo) == 0 and float(hi) == pytest.approx(final_box[a], rel=1e-11)
        assert c.request("GET", f"/jobs/{job.id}/export.vtu", params={"state": "initial"}).status_code == 200
        r = c._http.get(f"/jobs/{job.id}/export.vtu", params={"direction": "transverse"})
        assert (r.status_code, r.json()["detail"]) == (404, "direction 'transverse' was not loaded; loaded: axial")
        assert c._http.get(f"/jobs/{job.id}/export.vtu", params={"state": "middle"}).status_code == 422
    with Client(service.base, service.tokens["bob"]) as bob, pytest.raises(NotFound):
        Job(bob, {"id": job.id}).download_export(tmp_path)


@e2e
def test_cli_jobs_show_download(service: Service, done: tuple[Job, Path], tmp_path: Path) -> None:
    job, path = done
    r = cli(service, "jobs")
    assert r.returncode == 0, r.stderr
    lines = r.stdout.splitlines()
    assert lines[0].split() == ["ID", "STATUS", "DONE", "PARTICLES", "CREATED", "WALL_S", "NAME"]
    row = next(ln for ln in lines if ln.startswith(job.id))
    assert row.split()[1:3] == ["succeeded", "100%"] and row.endswith("export job")
    r = cli(service, "jobs", "--status", "running", "--limit", "5")
    assert r.returncode == 0 and job.id not in r.stdout
    r = cli(service, "jobs", "--state", "succeeded", "--json")
    assert job.id in [j["id"] for j in json.loads(r.stdout)]

    r = cli(service, "show", job.id)
    assert r.returncode == 0 and r.stdout.splitlines()[0] == f"job {job.id}: succeeded"
    assert "sigma_max" in r.stdout and "export job" in r.stdout
    assert json.loads(cli(service, "show", job.id, "--json").stdout)["summary"] == job.summary

    for args, name in ((["--format", "h5"], f"{job.id}.h5"), (["--what", "curves.csv"], f"{job.id}-curves.csv"),
                       (["--format", "vtk", "--state", "peak"], f"{job.id}-peak.vtu"),
                       (["--what", "export.data", "--direction", "axial"], f"{job.id}-axial-final.data")):
        r = cli(service, "download", job.id, *args, "-o", str(tmp_path))
        assert r.returncode == 0, r.stderr
        assert r.stdout.strip() == str(tmp_path / name) and (tmp_path / name).stat().st_size > 0
    assert (tmp_path / f"{job.id}.h5").read_bytes() == path.read_bytes()
    assert (tmp_path / f"{job.id}-curves.csv").read_text().startswith("direction,index,strain,stress_xx")
    assert meshio.read(tmp_path / f"{job.id}-peak.vtu").points.shape[0] > job.summary["particles"]
    r = cli(service, "download", job.id, "--format", "vtk", "-o", str(tmp_path / "named.vtu"))
    assert r.returncode == 0 and (tmp_path / "named.vtu").is_file()


@e2e
def test_cli_download_lammps_parsed_back(service: Service, done: tuple[Job, Path], tmp_path: Path) -> None:
    """`nacrelab download ID --format lammps`: the data file of the final state, read back with a
    parser of the format (tests/lammps_format.py) and checked against the HDF5 result."""
    job, path = done
    r = cli(service, "download", job.id, "--format", "lammps", "-o", str(tmp_path))
    assert r.returncode == 0, r.stderr
    saved = tmp_path / f"{job.id}-final.data"
    assert r.stdout == f"{saved}\n" and r.stderr == ""
    d = parse_lammps(saved.read_text())
    with h5py.File(path) as f:
        radius, phase, pairs = f["particles/radius"][()], f["particles/phase"][()], f["bonds/pairs"][()]
        final = f["states/axial/final"]
        box, position, broken = final["box"][()], final["position"][()], final["broken"][()]
        density = json.loads(f.attrs["spec"])["solver"]["particle_density"]
    n, nb = len(radius), len(pairs)
    assert (d["atoms"], d["bonds"], d["atom types"], d["bond types"]) == (n, nb, 2, 2)
    assert (n, nb) == (job.summary["particles"], job.summary["bonds"])
    for a, name in enumerate("xyz"):  # the deformed cell at the end, 12 significant digits
        assert d["box"][name][0] == 0 and d["box"][name][1] == pytest.approx(box[a], rel=1e-11)
    atoms, bonds = d["Atoms"], d["Bonds"]
    np.testing.assert_array_equal(atoms[:, 0], np.arange(1, n + 1))
    np.testing.assert_array_equal(atoms[:, 1], phase + 1)  # atom type 1 tablet, 2 interface
    np.testing.assert_allclose(atoms[:, 2:5], np.mod(position, box), rtol=1e-11, atol=1e-11 * box.max())
    np.testing.assert_allclose(atoms[:, 5], 2 * radius, rtol=1e-11)
    assert np.all(atoms[:, 6] == density)
    np.testing.assert_array_equal(bonds[:, 0], np.arange(1, nb + 1))
    np.testing.assert_array_equal(bonds[:, 2:4] - 1, pairs)
    np.testing.assert_array_equal(bonds[:, 1], np.where(broken, 2, 1))  # bond type 2: broken by the end
    assert int(broken.sum()) == sum(job.summary["broken_bonds"].values()) > 0


@e2e
def test_cli_errors_are_one_line(service: Service, done: tuple[Job, Path], tmp_path: Path) -> None:
    job, _ = done
    cases = [
        (("show", "0" * 32), 1, "nacrelab show: 404: Job not found\n"),
        (("cancel", job.id), 1, f"nacrelab cancel: job {job.id} had already ended (succeeded)\n"),
        (("download", job.id, "--format", "vtk", "--state", "init", "--direction", "transverse", "-o",
          str(tmp_path)), 1, "nacrelab download: 404: direction 'transverse' was not loaded; loaded: axial\n"),
        (("download", job.id, "--format", "csv", "--state", "peak"), 2,
         "nacrelab download: --direction and --state apply to export.vtu and export.data, not curves.csv\n"),
        (("download", job.id, "--format", "h5", "--what", "export.vtu"), 2,
         "nacrelab download: --format h5 and --what export.vtu disagree\n"),
    ]
    for args, code, err in cases:
        r = cli(service, *args)
        assert (r.returncode, r.stderr, r.stdout) == (code, err, ""), args
    r = cli(service, "show", job.id, token="wrong")
    assert (r.returncode, r.stderr) == (1, "nacrelab show: 401: Invalid token (set NACRELAB_TOKEN)\n")
    r = cli(service, "jobs", "--url", f"http://127.0.0.1:{free_port()}")
    assert r.returncode == 1 and r.stderr.startswith("nacrelab jobs: cannot reach ") and "Traceback" not in r.stderr
    assert cli(service, "show", job.id, token=service.tokens["bob"]).returncode == 1  # not bob's
    assert list(tmp_path.iterdir()) == []  # nothing half-written


@e2e
def test_cli_cancel_a_running_job(service: Service) -> None:
    with Client(service.base, service.tokens["alice"]) as c:
        job = c.submit(bulk_spec(2000, seed=62, name="export cancel"))
        assert isinstance(job, Job)
        wait_for(lambda: job.refresh().status == "running" and (job.progress or {}).get("step"), 600, 0.1,
                 "the job to run")
        r = cli(service, "cancel", job.id)
        assert r.returncode == 0, r.stderr
        assert r.stdout in (f"job {job.id}: cancel requested (it stops at its next progress report)\n",
                            f"job {job.id}: cancelled\n")
        assert job.wait(progress=False, poll_s=0.2, timeout_s=120).status == "cancelled"


def test_version_prints_the_package_and_the_code_key() -> None:
    from engine import __version__, provenance

    r = subprocess.run([PY, "-m", "nacrelab.cli", "--version"], capture_output=True, text=True, timeout=60,
                       cwd=ROOT)
    assert r.returncode == 0 and r.stderr == ""
    assert r.stdout.startswith(f"nacrelab {__version__} (code_version {provenance.code_key()}")


if __name__ == "__main__":
    sys.exit(pytest.main([__file__, "-v"]))
