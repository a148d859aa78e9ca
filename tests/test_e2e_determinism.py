"""Determinism: one worker or two (hence other batch sizes, another grouping of runs into
batches and another order of segments) give identical shards and tables (docs/architecture.md,
"Randomness and determinism")."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import pytest
from conftest import run_pipeline, study_content

pytestmark = pytest.mark.slow


def test_one_worker_gives_what_two_give(
    resume_study: Path, reference: dict[str, Any], tmp_path: Path
) -> None:
    result = run_pipeline("run", str(resume_study), "--out", str(tmp_path), "--workers", "1")
    assert result.returncode == 0, result.stdout
    manifest = json.loads((tmp_path / "resume" / "manifest.json").read_text())
    # one worker: batches of 4 (both hand-coded teams of a size in one batch); two: of 2
    assert manifest["plan"]["batch_size"] == 4
    assert study_content(tmp_path / "resume") == reference
