from __future__ import annotations

from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]


def _pick_urdf() -> Path:
    project = ROOT / "worlds" / "robots" / "xperience_upper_body.urdf"
    if project.is_file():
        return project
    import pybullet_data

    return Path(pybullet_data.getDataPath()) / "kuka_iiwa" / "model.urdf"


@pytest.fixture(scope="session")
def urdf_path() -> Path:
    return _pick_urdf()
