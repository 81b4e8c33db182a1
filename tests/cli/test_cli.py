"""The console script exists and lists the subcommands of DESIGN.md."""

import json
import subprocess
import sys
from pathlib import Path

import h5py

BIN = Path(sys.executable).parent / "nacrelab"


def test_help_lists_subcommands():
    out = subprocess.run([str(BIN), "--help"], capture_output=True, text=True, check=True).stdout
    for cmd in ("simulate", "serve", "worker", "user", "submit"):
        assert cmd in out, f"{cmd} missing from nacrelab --help"


def test_missing_spec_file_is_a_clear_error(tmp_path):
    r = subprocess.run([str(BIN), "simulate", str(tmp_path / "nope.json"), "-o", str(tmp_path / "o.h5")],
                       capture_output=True, text=True)
    assert r.returncode != 0
    assert "Traceback" not in r.stderr


def test_simulate_writes_hdf5_and_prints_the_summary(tmp_path):
    spec = {"name": "cli bulk", "geometry": {"type": "bulk", "box_aspect": [3, 1, 1]},
            "tablet": {"young_modulus": 1.0e11, "poisson_ratio": 0.2, "strength": 1.0e9},
            "loading": {"directions": ["axial"]}, "discretization": {"particles": 400, "seed": 4},
            "solver": {"mode": "moduli"}}
    (tmp_path / "s.json").write_text(json.dumps(spec))
    out = tmp_path / "o.h5"
    r = subprocess.run([str(BIN), "simulate", str(tmp_path / "s.json"), "-o", str(out), "--json"],
                       capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr
    summary = json.loads(r.stdout)
    assert summary["particles"] == 400 and summary["engine_version"]
    # 400 particles against a table measured at 3,000: 12% covers the seed scatter at this n
    assert abs(summary["E"] / 1.0e11 - 1) < 0.12
    with h5py.File(out) as f:
        assert json.loads(f.attrs["summary"])["particles"] == 400
        assert "bonds/pairs" in f and "particles/position" in f


def test_simulate_bad_spec_names_the_field_and_range(tmp_path):
    (tmp_path / "bad.json").write_text(json.dumps({"name": "x", "tablet": {"poisson_ratio": 0.45}}))
    r = subprocess.run([str(BIN), "simulate", str(tmp_path / "bad.json"), "-o", str(tmp_path / "o.h5")],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 2
    assert "tablet.poisson_ratio" in r.stderr and "0.45" in r.stderr and "[0, 0.3]" in r.stderr
    assert "Traceback" not in r.stderr
