"""Shared fixtures: every test starts and ends with an empty py_trees blackboard."""

from __future__ import annotations

import py_trees
import pytest


@pytest.fixture(autouse=True)
def clean_blackboard():
    py_trees.blackboard.Blackboard.clear()
    yield
    py_trees.blackboard.Blackboard.clear()
