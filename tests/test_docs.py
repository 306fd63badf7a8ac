"""Documentation generated from the code stays in step with it."""

from __future__ import annotations

from pathlib import Path

from acas_marl.docgen import render

ROOT = Path(__file__).resolve().parent.parent


def test_environment_doc_is_generated_from_the_docstrings():
    on_disk = (ROOT / "docs/environment.md").read_text(encoding="utf-8")
    assert on_disk == render(), "docs/environment.md is stale: run python -m acas_marl.docgen"
