"""The README's world-file reference is the schema's, and the quick start names the two commands."""

from __future__ import annotations

from app.docs import README, updated_readme


def test_readme_world_reference_is_up_to_date():
    text = README.read_text(encoding="utf-8")
    assert updated_readme(text) == text, "README.md is stale: run `.venv/bin/python -m app.docs`"


def test_readme_quick_start_is_make_run_and_make_test():
    text = README.read_text(encoding="utf-8")
    assert "make run" in text and "make test" in text
    assert ".venv/bin/rerun recordings/" in text
