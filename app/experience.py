"""The experience store: learned motor knowledge on disk, under ``recordings/experience/`` by default.

Layout, per skill::

    <root>/<skill>/demonstrations.npz   raw coached demonstrations (joint trajectories at 500 Hz, queries)
    <root>/<skill>/mpg.npz              the trajectory database (DMPs) and its GP hyperparameters
    <root>/<skill>/selection.json       which candidate signals the model is indexed by, and why (optional)
    <root>/<skill>/manifest.json        format version, revision, the files and the config that made them

The demonstrations may carry each demonstration's wide candidate query (named signals with units
and resolutions, :class:`skills.motion.select.CandidateSignals`); the selection made from them
(:class:`skills.motion.select.QuerySelection`: the chosen names, every signal's relevance, each
subset tried with its leave-one-out error) is stored beside the model and hashed in the manifest
like the rest, so a revision of the skill carries the query it was indexed by. The store also keeps
the partner model of cooperative carrying (:mod:`skills.motion.partner_model`), learned in every
successful carry and read by the next::

    <root>/partner_model/model.npz      its sufficient statistics (kind ``partner_model``)
    <root>/partner_model/manifest.json  format version, revision, the file's SHA-256, evidence, runs, config

Every file is written atomically (temporary file in the same folder, then a rename) and carries
``format_version``; the manifest's ``revision`` counts the saves. The ``config`` stored with them
holds the world file (path and SHA-256), the seed and every parameter group used, so a model can be
traced to what made it.

Faults. :meth:`ExperienceStore.problem` checks a skill before it is used: the manifest parses and
is of this format, every file it lists has its SHA-256, and every ``.npz`` of the folder reads whole
(every array, so zip CRCs are checked) with the kind and format version expected. A damaged skill
is moved aside (:meth:`ExperienceStore.discard`, to ``<skill>.damaged``) before it is coached again;
:meth:`ExperienceStore.lock` makes sure two processes never coach the same skill at once, and
:meth:`save` replaces the files with SIGTERM and SIGINT held back, so a signal never leaves a skill
half-stored.
"""

from __future__ import annotations

import hashlib
import json
import shutil
import zipfile
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from app.storage import PathLock, StorageError, check_writable_dir, deferred_signals, describe_os_error, write_json_atomic
from skills.motion.generalize import FORMAT_VERSION, MPG, load_npz, save_npz_atomic
from skills.motion.partner_model import FEATURES, PartnerModel
from skills.motion.select import CandidateSignals, QuerySelection

DEFAULT_ROOT = Path("recordings") / "experience"
DEMONSTRATIONS = "demonstrations.npz"
MODEL = "mpg.npz"
MANIFEST = "manifest.json"
SELECTION = "selection.json"
#: Suffix of the folder a damaged skill is moved to before it is coached again.
DAMAGED_SUFFIX = ".damaged"
#: The partner model's skill name, file and npz kind.
PARTNER_MODEL = "partner_model"
PARTNER_MODEL_FILE = "model.npz"
PARTNER_MODEL_KIND = "partner_model"


def _read_manifest(path: Path) -> tuple[Any, str | None]:
    """(the manifest, None), or (None, what is wrong with it): missing, unreadable or of another format version.

    A manifest that is no JSON object is returned as it is: the caller's reading of its fields finds that.
    """
    try:
        manifest = json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        return None, "missing"
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as error:
        return None, f"unreadable ({type(error).__name__})"
    if isinstance(manifest, dict) and manifest.get("format_version") != FORMAT_VERSION:
        return None, f"format_version {manifest.get('format_version')!r}, not the supported {FORMAT_VERSION}"
    return manifest, None


def _hash_problem(file: Path, digest: str) -> str | None:
    """What is wrong with ``file`` against the manifest's SHA-256 ``digest`` (changed, missing, unreadable); None if it matches."""
    try:
        if file_sha256(file) != digest:
            return "its SHA-256 differs from the manifest's (changed or damaged)"
    except FileNotFoundError:
        return "missing"
    except OSError as error:
        return f"unreadable ({describe_os_error(error)})"
    return None


def npz_problem(path: Path, kind: str | None = None) -> str | None:
    """Why ``path`` is not a whole file of :func:`save_npz_atomic` (of ``kind`` if given), or None.

    Reads every array, so a truncated file, a flipped byte (zip CRC) or foreign content is found here
    rather than as a ``BadZipFile`` traceback where the file is used.
    """
    try:
        with np.load(path, allow_pickle=False) as data:
            if "meta" not in data.files:
                return "not a file of this project (no meta record)"
            meta = json.loads(str(data["meta"]))
            for name in data.files:
                data[name]  # noqa: B018 (reading checks the member's CRC)
    except FileNotFoundError:
        return "missing"
    except (OSError, ValueError, EOFError, zipfile.BadZipFile, zipfile.LargeZipFile, KeyError, UnicodeDecodeError) as error:
        return f"unreadable ({type(error).__name__}: {str(error).splitlines()[0] if str(error) else 'empty'})"
    if not isinstance(meta, dict):
        return "not a file of this project (meta is not a table)"
    if kind is not None and meta.get("kind") != kind:
        return f"a {meta.get('kind')!r} file where a {kind!r} file belongs"
    if meta.get("kind") in ("mpg", "demonstrations", PARTNER_MODEL_KIND) and meta.get("format_version") != FORMAT_VERSION:
        return f"format_version {meta.get('format_version')!r}, not the supported {FORMAT_VERSION}"
    return None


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
    candidates : CandidateSignals, optional
        Each demonstration's wide candidate query (M rows), named, with units.
    """

    queries: NDArray[np.float64]
    targets: NDArray[np.float64]
    final_positions: NDArray[np.float64]
    trajectories: list[NDArray[np.float64]]
    dt: float
    joint_names: tuple[str, ...]
    candidates: CandidateSignals | None = None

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
        if self.candidates is not None and len(self.candidates) != m:
            raise ValueError(f"candidates: expected {m} rows (one per demonstration), got {len(self.candidates)}")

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

    # --- checking ------------------------------------------------------------------------------
    def problem(self, skill: str) -> tuple[Path, str] | None:
        """(the file, what is wrong with it) for the first damaged or missing file of ``skill``; None if it is whole."""
        folder = self.folder(skill)
        path = folder / MANIFEST
        manifest, reason = _read_manifest(path)
        if reason is not None:
            return path, reason
        try:
            listed = {entry["path"]: entry["sha256"] for entry in manifest["files"].values()}
        except (AttributeError, KeyError, TypeError):
            return path, "not a manifest of this project"
        for name in (DEMONSTRATIONS, MODEL):
            if name not in listed:
                return path, f"does not list {name}"
        for name, digest in listed.items():
            if "/" in str(name) or str(name).startswith("."):
                return path, f"lists a file outside the skill's folder ({name!r})"
            file = folder / str(name)
            reason = _hash_problem(file, digest)
            if reason is not None:
                return file, reason
        kinds = {DEMONSTRATIONS: "demonstrations", MODEL: "mpg"}
        for file in sorted(folder.glob("*.npz")):
            reason = npz_problem(file, kinds.get(file.name))
            if reason is not None:
                return file, reason
        return None

    def verify(self, skill: str, recover: str) -> None:
        """StorageError naming the damaged file of ``skill`` and how to recover (``recover``), if any."""
        found = self.problem(skill)
        if found is not None:
            file, reason = found
            raise StorageError(f"experience store: {file}: {reason}; {recover}")

    def discard(self, skill: str) -> Path | None:
        """Move a damaged skill's folder aside to ``<skill>.damaged`` (replacing an older one); its new path."""
        folder = self.folder(skill)
        if not folder.exists():
            return None
        aside = folder.with_name(folder.name + DAMAGED_SUFFIX)
        shutil.rmtree(aside, ignore_errors=True)
        folder.rename(aside)
        return aside

    def lock(self, skill: str) -> PathLock:
        """The lock (not yet taken) that one process holds while it coaches ``skill``: ``<root>/<skill>.lock``."""
        return PathLock(self.folder(skill))

    def check_writable(self) -> None:
        """StorageError if the store's folder cannot be written (asked before minutes of coaching)."""
        try:
            check_writable_dir(self.root)
        except OSError as error:
            raise StorageError(f"experience store: cannot write {self.root} ({describe_os_error(error)}): "
                               f"make it writable, or point the world's store_dir / --store elsewhere") from None

    # --- writing -------------------------------------------------------------------------------
    def save(self, skill: str, demonstrations: Demonstrations, model: MPG, config: dict[str, Any],
             selection: QuerySelection | None = None) -> dict[str, Path]:
        """Write the demonstrations, the model, the query selection (if any) and the manifest (each atomically, all with signals held back); returns the paths.

        Raises
        ------
        StorageError
            If a file cannot be written (no space, read-only); the message names it.
        """
        try:
            with deferred_signals():
                return self._save(skill, demonstrations, model, config, selection)
        except OSError as error:
            raise StorageError(f"experience store: cannot save {skill} ({describe_os_error(error)})") from None

    def seal(self, skill: str, **files: Path) -> None:
        """Add ``files`` (written beside the skill's own, e.g. the hand-path model) with their SHA-256 to the manifest."""
        manifest = self.manifest(skill) or {}
        for key, path in files.items():
            manifest.setdefault("files", {})[key] = {"path": Path(path).name, "sha256": file_sha256(path)}
        try:
            write_json_atomic(self.folder(skill) / MANIFEST, manifest)
        except OSError as error:
            raise StorageError(f"experience store: cannot save {skill} ({describe_os_error(error)})") from None

    def _save(self, skill: str, demonstrations: Demonstrations, model: MPG, config: dict[str, Any],
              selection: QuerySelection | None) -> dict[str, Path]:
        folder = self.folder(skill)
        lengths = np.array([len(t) for t in demonstrations.trajectories])
        candidates = demonstrations.candidates
        meta = {
            "format_version": FORMAT_VERSION,
            "kind": "demonstrations",
            "skill": skill,
            "dt": demonstrations.dt,
            "joint_names": list(demonstrations.joint_names),
            "candidates": None if candidates is None else candidates.describe(),
            "config": config,
        }
        extra = {} if candidates is None else {"candidate_values": candidates.values}
        demos_path = save_npz_atomic(
            folder / DEMONSTRATIONS, meta, queries=np.asarray(demonstrations.queries), targets=np.asarray(demonstrations.targets),
            final_positions=np.asarray(demonstrations.final_positions), lengths=lengths,
            joints=np.concatenate(demonstrations.trajectories, axis=0), **extra,
        )
        model_path = model.save(folder / MODEL, {"skill": skill, **config})
        files = {
            "demonstrations": {"path": demos_path.name, "sha256": file_sha256(demos_path)},
            "model": {"path": model_path.name, "sha256": file_sha256(model_path)},
        }
        paths = {"demonstrations": demos_path, "model": model_path}
        selection_path = folder / SELECTION
        if selection is not None:
            write_json_atomic(selection_path, {"format_version": FORMAT_VERSION, "kind": "query_selection", "skill": skill,
                                               **selection.as_dict()})
            files["selection"] = {"path": selection_path.name, "sha256": file_sha256(selection_path)}
            paths["selection"] = selection_path
        else:
            selection_path.unlink(missing_ok=True)  # an older revision's selection does not describe this model
        previous = self.manifest(skill)
        manifest = {
            "format_version": FORMAT_VERSION,
            "skill": skill,
            "revision": (previous or {}).get("revision", 0) + 1,
            "files": files,
            "n_demonstrations": len(demonstrations),
            "query": list(model.query_names) if model.query_names is not None else None,
            "config": config,
        }
        manifest_path = folder / MANIFEST
        write_json_atomic(manifest_path, manifest)
        return {**paths, "manifest": manifest_path}

    # --- reading -------------------------------------------------------------------------------
    def load_demonstrations(self, skill: str) -> Demonstrations:
        meta, arrays = load_npz(self.folder(skill) / DEMONSTRATIONS, "demonstrations")
        bounds = np.concatenate([[0], np.cumsum(arrays["lengths"])])
        joints = arrays["joints"]
        trajectories = [joints[a:b] for a, b in zip(bounds[:-1], bounds[1:])]
        described = meta.get("candidates")
        candidates = None
        if described is not None:
            candidates = CandidateSignals(tuple(d["name"] for d in described), tuple(d["unit"] for d in described),
                                          arrays["candidate_values"], np.array([d["resolution"] for d in described], dtype=float))
        return Demonstrations(arrays["queries"], arrays["targets"], arrays["final_positions"], trajectories, float(meta["dt"]),
                              tuple(meta["joint_names"]), candidates)

    def load_selection(self, skill: str) -> QuerySelection | None:
        """The query selection stored with ``skill``; None if it was indexed by the hand choice.

        Raises
        ------
        ValueError
            If the file is of another kind or format version.
        """
        path = self.folder(skill) / SELECTION
        if not path.exists():
            return None
        data = json.loads(path.read_text(encoding="utf-8"))
        if data.get("kind") != "query_selection" or data.get("format_version") != FORMAT_VERSION:
            raise ValueError(f"{path}: not a query selection of format_version {FORMAT_VERSION}")
        return QuerySelection.from_dict(data)

    def load_model(self, skill: str) -> MPG:
        return MPG.load(self.folder(skill) / MODEL)

    # --- the partner model ----------------------------------------------------------------------
    def partner_model_problem(self) -> tuple[Path, str] | None:
        """(the file, what is wrong) for a damaged partner model; None when it is whole or not stored at all."""
        folder = self.folder(PARTNER_MODEL)
        path = folder / MANIFEST
        if not folder.exists():
            return None
        manifest, reason = _read_manifest(path)
        if reason is not None:
            return path, reason
        try:
            entry = manifest["files"]["model"]
            name, digest = str(entry["path"]), entry["sha256"]
        except (AttributeError, KeyError, TypeError):
            return path, "not a partner-model manifest of this project"
        if name != PARTNER_MODEL_FILE:
            return path, f"lists {name!r}, not {PARTNER_MODEL_FILE}"
        file = folder / name
        reason = _hash_problem(file, digest) or npz_problem(file, PARTNER_MODEL_KIND)
        if reason is not None:
            return file, reason
        meta, arrays = load_npz(file, PARTNER_MODEL_KIND)
        if tuple(meta.get("features", ())) != FEATURES:
            return file, f"a model of the features {meta.get('features')!r}, not {list(FEATURES)}"
        try:
            PartnerModel.from_arrays(arrays)
        except ValueError as error:
            return file, str(error)
        return None

    def load_partner_model(self) -> tuple[PartnerModel, dict[str, Any]] | None:
        """The stored partner model and where it came from (path, revision, SHA-256, evidence, runs); None if none is stored.

        Raises
        ------
        StorageError
            One line naming the damaged file (and how to carry on) when the stored model is damaged.
        """
        found = self.partner_model_problem()
        if found is not None:
            file, reason = found
            raise StorageError(f"experience store: {file}: {reason}; remove {self.folder(PARTNER_MODEL)} (the robot learns "
                               f"the partner anew) or set [params.prediction] prior = false")
        folder = self.folder(PARTNER_MODEL)
        if not (folder / MANIFEST).exists():
            return None
        manifest = json.loads((folder / MANIFEST).read_text(encoding="utf-8"))
        _, arrays = load_npz(folder / PARTNER_MODEL_FILE, PARTNER_MODEL_KIND)
        model = PartnerModel.from_arrays(arrays)
        return model, {"path": str(folder / PARTNER_MODEL_FILE), "revision": manifest.get("revision"),
                       "sha256": manifest["files"]["model"]["sha256"], "evidence_s": round(model.evidence_s, 3), "runs": model.runs}

    def save_partner_model(self, model: PartnerModel, config: dict[str, Any]) -> dict[str, Any]:
        """Store ``model`` as the next revision of ``partner_model`` (file and manifest atomically, signals held back).

        Returns what :meth:`load_partner_model` would report of it. Raises StorageError (one line) if it cannot be written.
        """
        folder = self.folder(PARTNER_MODEL)
        try:
            with deferred_signals():
                previous = self.manifest(PARTNER_MODEL) if (folder / MANIFEST).exists() else None
                meta = {"format_version": FORMAT_VERSION, "kind": PARTNER_MODEL_KIND, "features": list(FEATURES), "config": config}
                path = save_npz_atomic(folder / PARTNER_MODEL_FILE, meta, **model.arrays())
                digest = file_sha256(path)
                revision = (previous or {}).get("revision", 0) + 1
                write_json_atomic(folder / MANIFEST, {
                    "format_version": FORMAT_VERSION, "skill": PARTNER_MODEL, "revision": revision,
                    "files": {"model": {"path": path.name, "sha256": digest}}, "features": list(FEATURES),
                    "evidence_s": round(model.evidence_s, 3), "runs": model.runs, "config": config,
                })
        except (OSError, json.JSONDecodeError) as error:
            reason = describe_os_error(error) if isinstance(error, OSError) else "its manifest is unreadable"
            raise StorageError(f"experience store: cannot save {PARTNER_MODEL} in {self.root} ({reason})") from None
        return {"path": str(path), "revision": revision, "sha256": digest, "evidence_s": round(model.evidence_s, 3),
                "runs": model.runs}
