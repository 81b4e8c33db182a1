"""docs/spec.md is generated from the spec models: it must not drift from them."""

from pathlib import Path

from engine.spec_doc import markdown

ROOT = Path(__file__).resolve().parents[2]


def test_spec_reference_is_up_to_date():
    on_disk = (ROOT / "docs" / "spec.md").read_text().rstrip("\n")
    assert on_disk == markdown().rstrip("\n"), "run: python -m engine.spec_doc > docs/spec.md"
