"""Shared test setup.

- The data directory (registry, results, Numba cache) is `.pytest-data/` in the project, so the
  compile cost is paid once per machine, not per test.
- A run in which no test passed is a failure (pytest alone exits 0 when everything is skipped).
"""

from __future__ import annotations

import os
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
os.environ.setdefault("NACRELAB_DATA_DIR", str(ROOT / ".pytest-data"))
Path(os.environ["NACRELAB_DATA_DIR"]).mkdir(parents=True, exist_ok=True)

_passed = 0


def pytest_runtest_logreport(report):  # noqa: D103
    global _passed
    if report.when == "call" and report.passed:
        _passed += 1


def pytest_sessionfinish(session, exitstatus):  # noqa: D103
    if exitstatus == 0 and _passed == 0:
        session.exitstatus = 5  # no test ran: CI must fail
