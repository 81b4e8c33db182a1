"""The example notebooks (examples/notebooks/) executed against the real service: the API (uvicorn),
one Celery worker and a private redis-server, real processes only, as the other service tests.

Each notebook runs top to bottom in a fresh IPython kernel (nbclient) with `NACRELAB_URL` and
`NACRELAB_TOKEN` set to that service, in a temporary folder (the files it downloads stay out of
the checkout). The kernel is the test's own interpreter: a kernel spec written for this test that
launches `sys.executable -m ipykernel_launcher` (ipykernel installed in the venv), so no user-wide
Jupyter install or kernel of the same name can stand in for it. Every notebook ends in a cell that
asserts what it shows and prints `CHECKS {json}`; a failed assertion fails the cell and the test,
and the test checks the printed values again. The committed notebooks carry no outputs.
"""

from __future__ import annotations

import json
import os
import sys
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import nbformat
import pytest
from harness import ROOT, Service, service_on_own_redis
from jupyter_client.kernelspec import KernelSpecManager
from jupyter_client.manager import AsyncKernelManager
from nbclient import NotebookClient
from nbclient.exceptions import CellExecutionError

e2e = pytest.mark.e2e

NOTEBOOKS = ROOT / "examples" / "notebooks"
NAMES = ["01_rve_job.ipynb", "02_study_sweep.ipynb", "03_hdf5_and_vtu.ipynb"]
KERNEL = "nacrelab-test-venv"
CELL_TIMEOUT_S = 300  # one cell (a job's wait) on a busy 2-core machine; a notebook takes seconds


@pytest.fixture(scope="module")
def service(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Service]:
    with service_on_own_redis(tmp_path_factory.mktemp("notebooks"), users=("alice",)) as svc:
        yield svc


@pytest.fixture(scope="module")
def kernels(tmp_path_factory: pytest.TempPathFactory) -> KernelSpecManager:
    """A kernel spec directory holding one kernel: this interpreter running ipykernel."""
    root = tmp_path_factory.mktemp("kernels")
    (root / KERNEL).mkdir()
    (root / KERNEL / "kernel.json").write_text(json.dumps({
        "argv": [sys.executable, "-m", "ipykernel_launcher", "-f", "{connection_file}"],
        "display_name": "NacreLab test venv", "language": "python"}))
    return KernelSpecManager(kernel_dirs=[str(root)], ensure_native_kernel=False)


def execute(name: str, kernels: KernelSpecManager, cwd: Path, env: dict[str, str],
            extra: list[str] = ()) -> nbformat.NotebookNode:
    """The notebook executed in `cwd` (the committed file is left untouched), with `extra` code
    cells appended; it is also written there as `executed-<name>`, outputs and all."""
    nb = nbformat.read(NOTEBOOKS / name, as_version=4)
    nb.cells.extend(nbformat.v4.new_code_cell(src) for src in extra)
    km = AsyncKernelManager(kernel_name=KERNEL, kernel_spec_manager=kernels)
    client = NotebookClient(nb, km=km, timeout=CELL_TIMEOUT_S, kernel_name=KERNEL,
                            resources={"metadata": {"path": str(cwd)}})
    try:
        client.execute(env=env, cwd=str(cwd), cleanup_kc=True)  # the kernel is shut down after
    finally:
        nbformat.write(nb, cwd / f"executed-{name}")  # pytest keeps the last runs' tmp folders: a look
    return nb


def stdout_of(cell: nbformat.NotebookNode) -> str:
    return "".join(o.get("text", "") for o in cell.get("outputs", []) if o.get("output_type") == "stream"
                   and o.get("name") == "stdout")


def checks_of(nb: nbformat.NotebookNode) -> dict[str, Any]:
    """The `CHECKS {json}` line the notebook's last own cell printed."""
    own = [c for c in nb.cells if c.cell_type == "code"]
    lines = [line for c in own for line in stdout_of(c).splitlines() if line.startswith("CHECKS ")]
    assert len(lines) == 1, [stdout_of(c) for c in own[-3:]]
    return json.loads(lines[0].removeprefix("CHECKS "))


def test_the_notebooks_are_committed_without_outputs() -> None:
    assert sorted(p.name for p in NOTEBOOKS.glob("*.ipynb")) == NAMES
    for name in NAMES:
        nb = nbformat.read(NOTEBOOKS / name, as_version=4)
        nbformat.validate(nb)
        code = [c for c in nb.cells if c.cell_type == "code"]
        assert code, name
        for c in code:
            assert c.outputs == [] and c.execution_count is None, (name, c.source[:80])
        assert nb.metadata["kernelspec"]["name"] == "python3"
        text = "\n".join(c.source for c in code)
        assert "Client()" in text and "127.0.0.1" not in text and "TOKEN" in "".join(
            c.source for c in nb.cells if c.cell_type == "markdown")  # the environment's, never a literal


@e2e
@pytest.mark.parametrize("name", NAMES)
def test_the_notebook_runs_against_the_service(name: str, service: Service, kernels: KernelSpecManager,
                                               tmp_path: Path) -> None:
    env = {**_env(), "NACRELAB_URL": service.base, "NACRELAB_TOKEN": service.tokens["alice"]}
    t0 = time.monotonic()
    try:
        nb = execute(name, kernels, tmp_path, env, extra=["import sys; print('KERNEL', sys.executable)"])
    except CellExecutionError as exc:
        pytest.fail(f"{name} failed:\n{exc}\n{service.logs()}")
    wall = time.monotonic() - t0
    print(f"{name}: executed in {wall:.1f} s")
    assert stdout_of(nb.cells[-1]).split() == ["KERNEL", sys.executable]  # the venv's interpreter ran it
    checks = checks_of(nb)
    if name.startswith("01"):
        assert checks["status"] == "succeeded" and checks["records"] > 10
        assert 0 < checks["reuss"] < checks["E_x"] < checks["voigt"] and checks["sigma_max"] > 0
    elif name.startswith("02"):
        assert checks["rows"] == 6
        means, models = checks["E_x_mean"], checks["barthelat"]
        assert len(means) == len(models) == 3 and all(m > 0 for m in means)
        assert means == sorted(means) and models == sorted(models)
    else:
        assert checks["particles"] == checks["h5_particles"] == checks["summary_particles"] > 0
        assert checks["bonds"] > checks["broken_at_peak"] > 0
        assert sorted(p.name for p in (tmp_path / "nacrelab-output").iterdir()) == ["rve-axial-peak.vtu", "rve.h5"]
    # the plots were drawn (plotly figures as outputs), the committed file is unchanged
    assert any("application/vnd.plotly.v1+json" in o.get("data", {}) for c in nb.cells for o in c.get("outputs", []))
    assert all(c.outputs == [] for c in nbformat.read(NOTEBOOKS / name, as_version=4).cells
               if c.cell_type == "code")


@e2e
def test_a_notebook_with_a_wrong_token_fails_with_an_authentication_error(
        service: Service, kernels: KernelSpecManager, tmp_path: Path) -> None:
    env = {**_env(), "NACRELAB_URL": service.base, "NACRELAB_TOKEN": "not-a-token"}
    with pytest.raises(CellExecutionError, match="AuthenticationError"):
        execute(NAMES[0], kernels, tmp_path, env)


def _env() -> dict[str, str]:
    """This process's environment without a NacreLab address or token of its own, and plotly's
    figures as their JSON mime bundle whatever the environment says (no browser is opened)."""
    env = {k: v for k, v in os.environ.items() if k not in ("NACRELAB_URL", "NACRELAB_TOKEN")}
    return {**env, "PLOTLY_RENDERER": "plotly_mimetype"}
