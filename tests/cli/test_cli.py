"""The console script exists and lists the subcommands of DESIGN.md."""

import json
import os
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
        # moduli-only: the curve group of the loaded direction holds the static elastic line
        strain, stress = f["curves/axial/strain"][()], f["curves/axial/stress"][()]
    assert strain.tolist() == [0.0, 1e-3] and stress.shape == (2, 6) and not stress[0].any()
    # the slope is C11 (lateral strains held at 0), which bounds E (free lateral faces) from above
    assert stress[1, 0] / strain[1] >= summary["E"] > 0
    assert summary["sigma_max"] is None and summary["curves_route"] == "static"  # no loading run


def test_simulate_bad_spec_names_the_field_and_range(tmp_path):
    (tmp_path / "bad.json").write_text(json.dumps({"name": "x", "tablet": {"poisson_ratio": 0.45}}))
    r = subprocess.run([str(BIN), "simulate", str(tmp_path / "bad.json"), "-o", str(tmp_path / "o.h5")],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 2
    assert "tablet.poisson_ratio" in r.stderr and "0.45" in r.stderr and "[0, 0.3]" in r.stderr
    assert "Traceback" not in r.stderr


def test_a_bad_output_path_is_refused_before_the_run(tmp_path):
    """-o pointing at a folder, or under a path that cannot be created, fails at once with a message
    naming -o, not with a traceback after the whole run, which would lose the summary."""
    spec = {"name": "cli bulk", "geometry": {"type": "bulk", "box_aspect": [3, 1, 1]},
            "tablet": {"young_modulus": 1.0e11, "poisson_ratio": 0.2, "strength": 1.0e9},
            "loading": {"directions": ["axial"]}, "discretization": {"particles": 400, "seed": 4},
            "solver": {"mode": "moduli"}}
    (tmp_path / "s.json").write_text(json.dumps(spec))
    (tmp_path / "blocker").write_text("a file where a folder should be")
    for out in (tmp_path, tmp_path / "blocker" / "o.h5"):
        r = subprocess.run([str(BIN), "simulate", str(tmp_path / "s.json"), "-o", str(out)],
                           capture_output=True, text=True, timeout=120)
        assert r.returncode == 2, r.stderr
        assert f"-o {out}" in r.stderr and "Traceback" not in r.stderr
        assert r.stdout == ""  # refused before the run: no summary was computed


def test_configuration_flags_work_before_and_after_the_subcommand():
    """DESIGN: configuration flags are the same for every subcommand."""
    from nacrelab.cli import build_parser

    p = build_parser()
    assert p.parse_args(["--data", "D", "user", "add", "al"]).data == "D"
    assert p.parse_args(["user", "add", "al", "--data", "D"]).data == "D"
    assert p.parse_args(["worker", "--redis-url", "redis://h:1/0"]).redis_url == "redis://h:1/0"
    assert p.parse_args(["--database-url", "sqlite://", "submit", "s.json"]).database_url == "sqlite://"
    assert p.parse_args(["simulate", "s.json", "-o", "o.h5"]).data is None  # unset: the environment decides


def test_simulate_stamps_provenance_in_the_summary_and_the_file(tmp_path):
    """code_version, libraries, threads, host and spec_hash in the summary and as HDF5 root
    attributes; spec_hash is the canonical spec without its name, so two runs of one physics under
    two names share it."""
    from engine import ENGINE_VERSION, provenance

    spec = {"geometry": {"type": "bulk", "box_aspect": [3, 1, 1]},
            "tablet": {"young_modulus": 1.0e11, "poisson_ratio": 0.2, "strength": 1.0e9},
            "loading": {"directions": ["axial"]}, "discretization": {"particles": 400, "seed": 4},
            "solver": {"mode": "moduli"}}
    got = {}
    for name in ("first name", "second name"):
        (tmp_path / "s.json").write_text(json.dumps({"name": name, **spec}))
        out = tmp_path / f"{name.split()[0]}.h5"
        r = subprocess.run([str(BIN), "simulate", str(tmp_path / "s.json"), "-o", str(out), "--json"],
                           capture_output=True, text=True, timeout=600, env={**os.environ, "NUMBA_NUM_THREADS": "1"})
        assert r.returncode == 0, r.stderr
        summary = json.loads(r.stdout)
        with h5py.File(out) as f:
            attrs = dict(f.attrs)
            assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")]  # no temp file left
        for key in ("spec", "summary", "status", "engine_version", "created", "finished"):
            assert key in attrs, key
        cv = summary["code_version"]
        assert cv["package"] == ENGINE_VERSION == attrs["engine_version"]
        assert cv["key"] == f"{ENGINE_VERSION}+{cv['numbers_hash'][:16]}"
        assert json.loads(attrs["code_version"]) == cv and json.loads(attrs["summary"])["code_version"] == cv
        assert summary["libraries"] == json.loads(attrs["libraries"])
        assert set(summary["libraries"]) >= {"numpy", "numba", "scipy", "pyamg", "h5py"}
        assert summary["threads"] == int(attrs["threads"]) == 1
        assert summary["host"] == attrs["host"] and summary["host"]
        assert summary["spec_hash"] == attrs["spec_hash"]
        got[name] = summary
    a, b = got.values()
    assert a["spec_hash"] == b["spec_hash"] == provenance.spec_hash({"name": "x", **spec})


def test_a_bad_setting_is_one_line_naming_the_variable_not_a_traceback(tmp_path):
    """A bad NACRELAB_* environment value stops a command with exit 2 and the validator's message
    (the variable, the value, the allowed range) on stderr, for any command that reads the settings."""
    env = {**os.environ, "NACRELAB_RESULT_RETENTION_DAYS": "-3", "NACRELAB_DATA_DIR": str(tmp_path)}
    r = subprocess.run([str(BIN), "user", "list"], capture_output=True, text=True, env=env, timeout=120)
    assert r.returncode == 2, r.stderr
    assert "Traceback" not in r.stderr
    assert "NACRELAB_RESULT_RETENTION_DAYS = '-3'" in r.stderr and "36500" in r.stderr, r.stderr
    env = {**os.environ, "NACRELAB_USER_QUOTA_BYTES": "lots", "NACRELAB_DATA_DIR": str(tmp_path)}
    r = subprocess.run([str(BIN), "user", "list"], capture_output=True, text=True, env=env, timeout=120)
    assert r.returncode == 2 and "Traceback" not in r.stderr and "NACRELAB_USER_QUOTA_BYTES" in r.stderr, r.stderr
