"""The console script exists and lists the subcommands of DESIGN.md."""

import subprocess
import sys
from pathlib import Path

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
