"""The service boundary's own package (`contract/`): atomic writes, the outcome file, job ids, and the
import arrows it exists for (the API and the workers import it, never each other)."""

from __future__ import annotations

import ast
import json
import multiprocessing
import os
import stat
from pathlib import Path

import pytest

from contract.atomic import FILE_MODE, atomic_write
from contract.jobfiles import BadJobId, JobFiles, read_outcome, write_outcome
from contract.tasks import visibility_timeout_s

ROOT = Path(__file__).resolve().parents[2]


def test_atomic_write_lands_text_bytes_and_writers_and_leaves_no_temp_file(tmp_path: Path) -> None:
    path = tmp_path / "new" / "file.json"
    assert atomic_write(path, "first") and path.read_text() == "first"
    assert atomic_write(path, b"second") and path.read_bytes() == b"second"
    assert atomic_write(path, lambda tmp: tmp.write_text("third")) and path.read_text() == "third"
    assert stat.S_IMODE(path.stat().st_mode) == FILE_MODE  # as open() would make it, not mkstemp's 0600
    with pytest.raises(RuntimeError, match="the writer failed"):
        atomic_write(path, lambda tmp: (_ for _ in ()).throw(RuntimeError("the writer failed")))
    assert path.read_text() == "third"  # a failed write leaves the old content
    assert sorted(p.name for p in path.parent.iterdir()) == ["file.json"]


def test_atomic_write_without_replace_keeps_the_first_file(tmp_path: Path) -> None:
    path = tmp_path / "outcome.json"
    assert atomic_write(path, "mine", replace=False) is True
    assert atomic_write(path, "theirs", replace=False) is False
    assert path.read_text() == "mine" and [p.name for p in tmp_path.iterdir()] == ["outcome.json"]


def _race(path: str, i: int) -> bool:
    return write_outcome(Path(path), "failed", error=f"writer {i}", attempt=i) is not None


def test_of_many_processes_ending_one_job_exactly_one_outcome_is_written(tmp_path: Path) -> None:
    """Writers in separate processes (a worker and the API's reaper, two copies of a job): one
    wins, the file is whole and is the winner's, and no temp file is left."""
    path = tmp_path / "jobs" / "j" / "outcome.json"
    with multiprocessing.get_context("spawn").Pool(4) as pool:
        won = pool.starmap(_race, [(str(path), i) for i in range(16)])
    assert sum(won) == 1
    outcome = json.loads(path.read_text())
    assert outcome["error"] == f"writer {won.index(True)}"
    assert [p.name for p in path.parent.iterdir()] == ["outcome.json"]


def test_read_outcome_agrees_on_every_file(tmp_path: Path) -> None:
    files = JobFiles.of(tmp_path, "job1")
    assert read_outcome(files.outcome) is None
    written = write_outcome(files.outcome, "succeeded", summary={"E_x": float("nan")}, attempt=2, resumed=True)
    assert written is not None and written["summary"] == {"E_x": None}  # plain JSON
    assert read_outcome(files.outcome) == written
    for text, error in (("{half", "unreadable outcome file outcome.json"),
                        ("[1, 2]", "outcome file is not a JSON object"),
                        ('{"status": "done"}', "worker reported an unknown outcome status 'done'")):
        files.outcome.write_text(text)
        got = read_outcome(files.outcome)
        assert got["status"] == "failed" and got["error"] == error, text
    with pytest.raises(ValueError, match="an outcome's status"):
        write_outcome(tmp_path / "x.json", "running", attempt=1)


@pytest.mark.parametrize("job_id", ["../etc", "a/b", "", ".hidden", "x\n", "a" * 129, 7])
def test_a_job_id_that_is_not_a_plain_name_is_never_a_path(tmp_path: Path, job_id: object) -> None:
    with pytest.raises(BadJobId):
        JobFiles.of(tmp_path, job_id)  # type: ignore[arg-type]


def test_the_visibility_timeout_exceeds_the_longest_hard_limit() -> None:
    assert visibility_timeout_s(24 * 3600.0, 60.0) > 24 * 3600 + 60


def _imports(folder: str) -> dict[str, set[str]]:
    """Top-level packages each module of `folder` imports (at any depth of the module)."""
    out = {}
    for path in (ROOT / folder).rglob("*.py"):
        names = set()
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if isinstance(node, ast.Import):
                names |= {a.name.split(".")[0] for a in node.names}
            elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                names.add(node.module.split(".")[0])
        out[os.path.relpath(path, ROOT)] = names
    return out


@pytest.mark.parametrize(("folder", "forbidden"), [
    ("contract", {"backend", "worker", "nacrelab"}),
    ("worker", {"backend", "nacrelab"}),
    ("backend", {"worker", "nacrelab"}),
    ("engine", {"backend", "worker", "nacrelab", "contract"}),
])
def test_the_arrows_between_the_parts(folder: str, forbidden: set[str]) -> None:
    """The API and the workers meet only in `contract`; neither imports the other or the CLI; the
    engine knows nothing of the service."""
    wrong = {module: sorted(names & forbidden) for module, names in _imports(folder).items() if names & forbidden}
    assert wrong == {}
