"""The one way figures read the tree's blackboard: after the run, read-only, None when never written."""

from __future__ import annotations

from typing import Any

import py_trees
from py_trees.common import Access


def read_blackboard(key: str) -> Any:
    """The value of blackboard ``key`` (an absolute key such as ``/explore/model``), or None if unset."""
    client = py_trees.blackboard.Client(name="figures")
    client.register_key(key, access=Access.READ)
    return client.get(key) if client.exists(key) else None
