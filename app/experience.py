"""The experience store: learned motor knowledge on disk, under ``recordings/experience/`` by default.

Layout, per skill::

    <root>/<skill>/demonstrations.npz   raw coached demonstrations (joint trajectories at 500 Hz, queries)
    <root>/<skill>/mpg.npz              the trajectory database (DMPs) and its GP hyperparameters
    <root>/<skill>/manifest.json        format version, revision, the files and the config that made them

Every file is written atomically (temporary file in the same folder, then a rename) and carries
``format_version``; the manifest's ``revision`` counts the saves. The ``config`` stored with them
holds the world file (path and SHA-256), the seed and every parameter group used, so a model can be
traced to what made it.
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from app.storage import write_json_atomic
from skills.motion.generalize import FORMAT_VERSION, MPG, load_npz, save_npz_atomic

DEFAULT_ROOT = Path("recordings") / "experience"
DEMONSTRATIONS = "demonstrations.npz"
MODEL = "mpg.npz"
MANIFEST = "manifest.json"


@dataclass(frozen=True)
class Demonstrations:
    """Coached demonstrations of one skill.

    Attributes
    ----------
    queries : ndarray, shape (M, 3)
        Each demonstration's query: its final hand position as measured by the stereo cameras, m.
    targets : ndarray, shape (M, 3)
        Where the coach was asked to take the hand, m (base frame).
    final_positions : ndarray, shape (M, 3)
        The true final hand positions (forward kinematics), m.
    trajectories : list of ndarray, each (T_i, n)
        Joint positions sampled every ``dt``, rad.
    dt : float
        Sample period, s (1/500).
    joint_names : tuple of str
    """

    queries: NDArray[np.float64]
    targets: NDArray[np.float64]
    final_positions: NDArray[np.float64]
    trajectories: list[NDArray[np.float64]]
    dt: float
    joint_names: tuple[str, ...]

    def __post_init__(self) -> None:
        m = len(self.trajectories)
        for name in ("queries", "targets", "final_positions"):
            array = np.asarray(getattr(self, name), dtype=float)
            if array.shape != (m, 3):
                raise ValueError(f"{name}: expected shape ({m}, 3), got {array.shape}")
            if not np.all(np.isfinite(array)):
                raise ValueError(f"{name}: contains NaN or infinity")
        for i, trajectory in enumerate(self.trajectories):
            if trajectory.ndim != 2 or trajectory.shape[1] != len(self.joint_names):
                raise ValueError(f"trajectories[{i}]: expected shape (T, {len(self.joint_names)}), got {trajectory.shape}")

    def __len__(self) -> int:
        return len(self.trajectories)


def file_sha256(path: str | Path) -> str:
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


class ExperienceStore:
    """Files of learned experience, one folder per skill."""

    def __init__(self, root: str | Path = DEFAULT_ROOT) -> None:
        self.root = Path(root)

    def folder(self, skill: str) -> Path:
        if not skill or "/" in skill or skill.startswith("."):
            raise ValueError(f"skill: expected a plain name, got {skill!r}")
        return self.root / skill

    def manifest(self, skill: str) -> dict[str, Any] | None:
        path = self.folder(skill) / MANIFEST
        if not path.exists():
            return None
        return json.loads(path.read_text(encoding="utf-8"))

    def has(self, skill: str) -> bool:
        return (self.folder(skill) / MODEL).exists() and (self.folder(skill) / DEMONSTRATIONS).exists()

    # --- writing -------------------------------------------------------------------------------
    def save(self, skill: str, demonstrations: Demonstrations, model: MPG, config: dict[str, Any]) -> dict[str, Path]:
        """Write the demonstrations, the model and the manifest (each atomically); returns the paths."""
        folder = self.folder(skill)
        lengths = np.array([len(t) for t in demonstrations.trajectories])
        meta = {
            "format_version": FORMAT_VERSION,
            "kind": "demonstrations",
            "skill": skill,
            "dt": demonstrations.dt,
            "joint_names": list(demonstrations.joint_names),
            "config": config,
        }
        demos_path = save_npz_atomic(
            folder / DEMONSTRATIONS, meta, queries=np.asarray(demonstrations.queries), targets=np.asarray(demonstrations.targets),
            final_positions=np.asarray(demonstrations.final_positions), lengths=lengths,
            joints=np.concatenate(demonstrations.trajectories, axis=0),
        )
        model_path = model.save(folder / MODEL, {"skill": skill, **config})
        previous = self.manifest(skill)
        manifest = {
            "format_version": FORMAT_VERSION,
            "skill": skill,
            "revision": (previous or {}).get("revision", 0) + 1,
            "files": {
                "demonstrations": {"path": demos_path.name, "sha256": file_sha256(demos_path)},
                "model": {"path": model_path.name, "sha256": file_sha256(model_path)},
            },
            "n_demonstrations": len(demonstrations),
            "config": config,
        }
        manifest_path = folder / MANIFEST
        write_json_atomic(manifest_path, manifest)
        return {"demonstrations": demos_path, "model": model_path, "manifest": manifest_path}

    # --- reading -------------------------------------------------------------------------------
    def load_demonstrations(self, skill: str) -> Demonstrations:
        meta, arrays = load_npz(self.folder(skill) / DEMONSTRATIONS, "demonstrations")
        bounds = np.concatenate([[0], np.cumsum(arrays["lengths"])])
        joints = arrays["joints"]
        trajectories = [joints[a:b] for a, b in zip(bounds[:-1], bounds[1:])]
        return Demonstrations(arrays["queries"], arrays["targets"], arrays["final_positions"], trajectories, float(meta["dt"]),
                              tuple(meta["joint_names"]))

    def load_model(self, skill: str) -> MPG:
        return MPG.load(self.folder(skill) / MODEL)
