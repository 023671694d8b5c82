"""The Rerun recorder: one ``.rrd`` file per run, written through an explicit ``rr.RecordingStream``.

Implements :class:`behaviours.ports.Recorder` plus the calls the runner makes every tick
(``set_time``, ``log_robot_state``, ``log_objects``, ``log_tree``). Entity paths and timelines
follow the Telemetry table of ``DESIGN.md``:

- timelines ``tick`` (sequence) and ``sim_time`` (duration, s), both set by :meth:`set_time`;
- ``/world/robot/...`` the URDF model; ``/world/robot/joints/<joint>`` its moving joint transforms;
- ``/world/table``, ``/world/objects/<name>``, ``/world/<path>`` points (class-coloured through the
  annotation context at ``/``: hovering a point names its class);
- ``/world/camera/{left,right}`` the pinholes, with their JPEG images at ``.../image`` and the 2-D
  features at ``/world/camera/<camera>/features`` (so images sit in their frusta);
- ``/bt/graph`` (status-coloured circles), ``/bt/graph/labels``, ``/bt/legend``, ``/bt/status/<NN>_<node>``
  (NN: pre-order index, so the lanes sort in tree order), ``/bt/blackboard`` (changed keys per tick),
  ``/bt/stats``; ``/log/bt``; ``/metrics/...``; ``/log/...``.

The recording never touches Rerun's global/default recording. Its sinks are a file and, for live
viewing, a gRPC viewer (:class:`LiveViewer`); it carries a name and properties (task, world, seed,
git revision). On close the file is compacted (``rerun rrd optimize``: a few hundred chunks instead
of thousands, so the viewer loads it fast).

Closing. A file sink only gets its footer (and passes ``rerun rrd verify``) when the stream is
flushed and its sinks are closed: :meth:`close` does ``flush`` then ``disconnect``. It is idempotent
and safe to call from a shutdown path triggered by a signal (see :mod:`app.telemetry.signals`);
every logging call after it is a no-op. A SIGKILL can still not be survived, so the stream is also
flushed every ``flush_interval_s`` of wall time (1 s), so that a killed run loses at most that much.

Batching. The per-tick rows of the scalar plots, the joint and object transforms and ``/bt/stats`` are kept and
sent as columns (one ``send_columns`` per entity) when the stream is flushed, or every
:data:`MAX_BUFFERED_ROWS` rows: the same rows, at the same times, as one ``log`` call each, for a
fraction of the interpreter time (a ``log`` call costs 0.1-0.7 ms; a tick logs about ten).

Naming. The stream writes to ``<path>.part`` and :meth:`close` renames it to ``path``: a file at
``path`` is always a finished recording. A killed run leaves its ``.part`` file, which reads back
with ``rerun rrd verify --check-footers false``.
"""

from __future__ import annotations

import errno
import os
import re
import subprocess
import sys
import tempfile
import threading
import time
import uuid
import xml.etree.ElementTree as ET
from concurrent.futures import Future, ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Mapping, Sequence

import numpy as np
import pyarrow as pa
import rerun as rr
from numpy.typing import ArrayLike, NDArray
from pydantic import BaseModel, ConfigDict, Field

from app.telemetry.blueprint import default_blueprint, task_blueprint
from app.telemetry.readback import rerun_cli
from behaviours.ports import ImageFeatures, StereoFrame

#: Buffered per-tick rows (every entity together) that are sent at once even before the next flush: bounds the memory
#: of a recorder that is never flushed; a flush (every ``flush_interval_s`` of wall time) sends them anyway.
MAX_BUFFERED_ROWS = 4096

__all__ = [
    "APPLICATION_ID",
    "MAX_BUFFERED_ROWS",
    "POINT_CLASSES",
    "LiveViewer",
    "ObjectShape",
    "TreeViewParams",
    "compact_recording",
    "git_revision",
    "RerunRecorder",
    "recording_id_for",
    "has_abandoned_streams",
    "partial_path_for",
    "sanitize_path",
    "STATUS_COLORS",
    "LABEL_COLORS",
]

APPLICATION_ID = "xperience"

#: Colours (0xRRGGBBAA) of py_trees statuses, in the graph and in the status lanes.
STATUS_COLORS: dict[str, int] = {
    "SUCCESS": 0x2E9D4AFF,  # green
    "FAILURE": 0xD8343BFF,  # red
    "RUNNING": 0x3B82F6FF,  # blue
    "INVALID": 0x9CA3AFFF,  # grey
}

#: Classes of the points and features the behaviours label: class id, colour (0xRRGGBBAA). They are
#: the annotation context at ``/``, so hovering a point in any view names its class. A label not
#: listed gets the next free id (from :data:`_FIRST_DYNAMIC_CLASS`) and a colour hashed from its name;
#: ``hypothesis <k>`` labels get ids from :data:`HYPOTHESIS_CLASS_BASE` + k.
POINT_CLASSES: dict[str, tuple[int, int]] = {
    "background": (0, 0x9CA3AFFF),  # grey: points off the table or on the hands
    "candidate": (1, 0xFACC15FF),  # yellow: a feature (or point) not yet seen to move with the object
    "confirmed": (2, 0x22C55EFF),  # green: moved with the object
    "excluded": (3, 0xEF4444FF),  # red: confirmed but no longer trusted for the motion estimate
    "object": (4, 0x3B82F6FF),  # blue: the fixated object's points
    "rejected": (5, 0xB91C1CFF),
    "demonstration": (6, 0xA78BFAFF),  # violet: coached demonstrations
    "generalized": (7, 0xF97316FF),  # orange: MPG output
    "actual": (8, 0x06B6D4FF),  # cyan: the executed path
    "target": (9, 0xEC4899FF),  # pink: a reach target / coaching target
    "unknown": (10, 0xFFFFFFFF),
}
#: Class id of ``hypothesis 0``; hypothesis k is this + k.
HYPOTHESIS_CLASS_BASE = 100
_FIRST_DYNAMIC_CLASS = 50
#: Colours of the hypotheses (k modulo its length), as in :mod:`app.telemetry.hypotheses`.
HYPOTHESIS_COLORS = np.array(
    [0xE6194BFF, 0x3CB44BFF, 0x4363D8FF, 0xF58231FF, 0x911EB4FF, 0x46F0F0FF, 0xF032E6FF, 0xBCF60CFF,
     0xFABEBEFF, 0x008080FF, 0xE6BEFFFF, 0x9A6324FF, 0xFFE119FF, 0x800000FF, 0xAAFFC3FF, 0x808000FF],
    dtype=np.uint32,
)
#: How many hypothesis classes the annotation context names.
HYPOTHESIS_CLASSES = 32
#: The colour of each class label (kept for callers that colour without class ids).
LABEL_COLORS: dict[str, int] = {label: color for label, (_, color) in POINT_CLASSES.items()}

_PALETTE = np.array(
    [0x1F77B4FF, 0xFF7F0EFF, 0x2CA02CFF, 0xD62728FF, 0x9467BDFF, 0x8C564BFF, 0xE377C2FF, 0x17BECFFF, 0xBCBD22FF],
    dtype=np.uint32,
)

_UNSAFE = re.compile(r"[^A-Za-z0-9_\-]+")
_HYPOTHESIS_LABEL = re.compile(r"hypothesis[ _](\d+)")


def sanitize_path(path: str) -> str:
    """An entity path relative part: ``/``-separated parts with only ``[A-Za-z0-9_-]`` in each.

    Leading/trailing/doubled slashes are dropped, other characters become ``_``.
    """
    parts = [_UNSAFE.sub("_", p).strip("_") or "_" for p in str(path).split("/") if p.strip()]
    if not parts:
        raise ValueError(f"empty entity path: {path!r}")
    return "/".join(parts)


PARTIAL_SUFFIX = ".part"
#: Streams whose file writer died (disk full, file too large). Rerun 0.41 waits forever for that writer
#: when such a stream is disconnected or dropped, so they are kept here, never dropped; a process
#: that has any ends with ``os._exit`` (see :func:`has_abandoned_streams`).
_ABANDONED: list[Any] = []


def has_abandoned_streams() -> bool:
    """Whether a recording's file writer failed in this process (its end must then skip interpreter shutdown)."""
    return bool(_ABANDONED)


def partial_path_for(path: str | Path) -> Path:
    """Where a recording of ``path`` is written until it is closed: ``<path>.part``."""
    path = Path(path)
    return path.with_name(path.name + PARTIAL_SUFFIX)


def recording_id_for(world_name: str, seed: int | None = None) -> str:
    """A deterministic recording id (a UUID string) for a world and seed: same run, same id."""
    return str(uuid.uuid5(uuid.NAMESPACE_URL, f"xperience/{world_name}/{seed}"))


def _label_color(label: str) -> int:
    if label in LABEL_COLORS:
        return LABEL_COLORS[label]
    h = 0
    for ch in label.encode():
        h = (h * 31 + ch) & 0xFFFFFFFF
    return int(_PALETTE[h % len(_PALETTE)])


def _check_labels(labels: Sequence[str], n: int) -> list[str]:
    if len(labels) not in (0, n):
        raise ValueError(f"labels: expected {n} labels (one per point), got {len(labels)}")
    return [str(label) for label in labels]


def annotation_classes(extra: Mapping[str, int] = {}) -> list[rr.ClassDescription]:
    """The annotation context's classes: :data:`POINT_CLASSES`, ``hypothesis 0..31`` and ``extra`` (label -> id)."""
    classes = [rr.ClassDescription(info=rr.AnnotationInfo(id=i, label=label, color=int(color)))
               for label, (i, color) in POINT_CLASSES.items()]
    classes += [rr.ClassDescription(info=rr.AnnotationInfo(id=HYPOTHESIS_CLASS_BASE + k, label=f"hypothesis {k}",
                                                           color=int(HYPOTHESIS_COLORS[k % len(HYPOTHESIS_COLORS)])))
                for k in range(HYPOTHESIS_CLASSES)]
    classes += [rr.ClassDescription(info=rr.AnnotationInfo(id=i, label=label, color=_label_color(label)))
                for label, i in extra.items()]
    return classes


def git_revision(cwd: str | Path | None = None) -> str:
    """The short git revision of the working tree (``+dirty`` when it has changes); ``"unknown"`` outside git."""
    try:
        rev = subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True, timeout=10,
                             cwd=cwd).stdout.strip()
        dirty = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"], capture_output=True, text=True,
                               timeout=10, cwd=cwd).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        return "unknown"
    return (rev + ("+dirty" if dirty else "")) if rev else "unknown"


@dataclass(frozen=True)
class LiveViewer:
    """Where to stream a recording live while its file is written.

    Attributes
    ----------
    spawn : bool
        Start a native viewer (``rerun``) listening on ``port`` and stream to it.
    connect : str, optional
        A viewer or gRPC server's URL (``rerun+http://HOST:PORT/proxy``), or ``HOST:PORT``.
    port : int
        Port of the spawned viewer.
    """

    spawn: bool = False
    connect: str | None = None
    port: int = 9876

    @property
    def url(self) -> str:
        if self.connect is None:
            return f"rerun+http://127.0.0.1:{self.port}/proxy"
        if "://" in self.connect:
            return self.connect
        return f"rerun+http://{self.connect}/proxy"


def _rgb_to_u32(color: ArrayLike) -> int:
    c = np.asarray(color, dtype=float).ravel()
    if c.size not in (3, 4):
        raise ValueError(f"color: expected 3 or 4 components, got {c.size}")
    if c.max(initial=0.0) <= 1.0:
        c = c * 255.0
    c = np.clip(np.round(c), 0, 255).astype(np.uint32)
    if c.size == 3:
        c = np.append(c, np.uint32(255))
    return int((c[0] << 24) | (c[1] << 16) | (c[2] << 8) | c[3])


def _check_pose(pose: ArrayLike, what: str) -> NDArray[np.float64]:
    t = np.asarray(pose, dtype=float)
    if t.shape != (4, 4):
        raise ValueError(f"{what}: expected a (4, 4) homogeneous transform, got shape {t.shape}")
    return t


def _jpeg(image: NDArray[np.uint8], quality: int) -> Any:
    """``image`` (h, w, 3) uint8 as rerun's JPEG-encoded image (the raw image where rerun cannot encode it)."""
    return rr.Image(np.ascontiguousarray(image)).compress(jpeg_quality=quality)


def _transform(pose: NDArray[np.float64], **kwargs: Any) -> rr.Transform3D:
    return rr.Transform3D(translation=pose[:3, 3], mat3x3=pose[:3, :3], **kwargs)


class TreeViewParams(BaseModel):
    """How the behaviour tree and the blackboard are drawn. Graph-view units are points at zoom 1."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    row: float = Field(20.0, gt=0, description="Vertical distance between consecutive nodes, graph units.")
    indent: float = Field(30.0, gt=0, description="Horizontal indent per tree depth, graph units.")
    node_radius: float = Field(7.0, gt=0, description="Radius of a node's status circle, graph units.")
    label_gap: float = Field(6.0, ge=0, description="Gap between a circle and its label, graph units.")
    char_width: float = Field(7.0, gt=0, description="Estimated width of one label character, graph units.")
    legend_offset: float = Field(30.0, gt=0, description="Legend distance right of the widest label, graph units.")
    summary_chars: int = Field(120, ge=8, description="Longest text of one blackboard value, characters.")
    point_radius_ui: float = Field(3.0, gt=0, description="Radius of 2-D features, UI points (any zoom).")
    point_radius_m: float = Field(0.004, gt=0, description="Radius of 3-D points, m.")


class _visual_only_urdf:
    """Context manager: a temporary copy of a URDF without its ``<collision>`` elements, mesh paths
    made absolute (the viewer never shows collision meshes, so the recording need not store them)."""

    def __init__(self, urdf_path: Path) -> None:
        self._source = Path(urdf_path).resolve()
        self._dir: tempfile.TemporaryDirectory | None = None

    def __enter__(self) -> Path:
        tree = ET.parse(self._source)
        for link in tree.getroot().iter("link"):
            for collision in link.findall("collision"):
                link.remove(collision)
        for mesh in tree.getroot().iter("mesh"):
            filename = mesh.get("filename", "")
            if filename and "://" not in filename and not os.path.isabs(filename):
                mesh.set("filename", str((self._source.parent / filename).resolve()))
        self._dir = tempfile.TemporaryDirectory(prefix="xperience-urdf-")
        out = Path(self._dir.name) / self._source.name
        tree.write(out, encoding="utf-8", xml_declaration=True)
        return out

    def __exit__(self, *exc: Any) -> None:
        if self._dir is not None:
            self._dir.cleanup()


def compact_recording(path: str | Path, *, timeout_s: float = 120.0) -> bool:
    """Compact ``path`` in place with ``rerun rrd optimize`` (merges the many small chunks a live
    recording writes into a few hundred; the viewer loads it much faster). Returns whether it did;
    on any failure the file is left as it was."""
    path = Path(path)
    if not path.is_file():
        return False
    tmp = path.with_name(f".{path.name}.compacting")
    cmd = [*rerun_cli(), "rrd", "optimize", str(path), "-o", str(tmp)]
    try:
        proc = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout_s)
        if proc.returncode != 0 or not tmp.is_file() or tmp.stat().st_size == 0:
            return False
        os.replace(tmp, path)
        return True
    except (OSError, subprocess.SubprocessError):
        return False
    finally:
        if tmp.exists():
            tmp.unlink(missing_ok=True)


@dataclass(frozen=True)
class ObjectShape:
    """Geometry of a world object for the 3-D view.

    Attributes
    ----------
    kind : str
        ``"box"`` or ``"cylinder"`` (axis along the object's z, centred on its origin).
    size : tuple of float
        Box: full edge lengths (x, y, z), m. Cylinder: (diameter, diameter, height), m — or use
        :meth:`cylinder`.
    color : tuple of float
        RGB(A), either in [0, 1] or in [0, 255].
    """

    kind: str
    size: tuple[float, float, float]
    color: tuple[float, ...] = (0.7, 0.7, 0.7)

    def __post_init__(self) -> None:
        if self.kind not in ("box", "cylinder"):
            raise ValueError(f"ObjectShape.kind: expected 'box' or 'cylinder', got {self.kind!r}")
        size = tuple(float(s) for s in self.size)
        if len(size) != 3 or not all(s > 0 for s in size):
            raise ValueError(f"ObjectShape.size: expected three positive lengths, got {self.size!r}")
        object.__setattr__(self, "size", size)
        _rgb_to_u32(self.color)

    @classmethod
    def box(cls, size: Sequence[float], color: Sequence[float] = (0.7, 0.7, 0.7)) -> "ObjectShape":
        return cls("box", tuple(size), tuple(color))  # type: ignore[arg-type]

    @classmethod
    def cylinder(cls, radius: float, height: float, color: Sequence[float] = (0.7, 0.7, 0.7)) -> "ObjectShape":
        return cls("cylinder", (2 * radius, 2 * radius, height), tuple(color))

    @property
    def radius(self) -> float:
        return self.size[0] / 2.0

    @property
    def height(self) -> float:
        return self.size[2]

    def archetype(self) -> Any:
        color = np.array([_rgb_to_u32(self.color)], dtype=np.uint32)
        if self.kind == "box":
            return rr.Boxes3D(half_sizes=[np.array(self.size) / 2.0], colors=color, fill_mode="solid")
        return rr.Cylinders3D(lengths=[self.height], radii=[self.radius], colors=color, fill_mode="solid")


class RerunRecorder:
    """Writes one ``.rrd`` recording; implements :class:`behaviours.ports.Recorder`.

    Parameters
    ----------
    path : str or Path
        Output file (``.rrd``); its directory is created.
    application_id : str
        Rerun application id, ``"xperience"``.
    recording_id : str, optional
        Explicit recording id. Default: :func:`recording_id_for` ``(world_name, seed)`` when
        ``world_name`` is given, else a random one.
    world_name, seed : optional
        Make the recording id deterministic.
    jpeg_quality : int
        JPEG quality (1–100) of the camera images.
    flush_interval_s : float
        Wall-clock period of the periodic flush, s, checked in :meth:`set_time` (a tick or a
        coaching step calls it far more often).
    blueprint : rerun.blueprint.Blueprint, optional
        Default blueprint sent with the file (default: :func:`task_blueprint` of ``task``).
    task : str, optional
        The task (or ``"coaching"``) whose blueprint the recording gets.
    name : str, optional
        The recording's name shown by the viewer (default: ``<world_name> (<task>)``).
    properties : mapping, optional
        Recording properties (str -> str / number), e.g. world, seed, git revision; sent with ``task``.
    live : LiveViewer, optional
        Also stream to a viewer while the file is written.
    compact : bool
        Compact the file on :meth:`close` (``rerun rrd optimize``), so it loads fast.
    graph : TreeViewParams, optional
        Layout of the tree graph, point radii, blackboard summaries.
    encode_in_thread : bool
        JPEG-encode the cameras' images on a thread of the recorder's own (the encoder releases the interpreter
        lock, so it runs on the second core beside the simulation); each image is logged, with the time it was
        logged at, when the next tick's time is set (or at :meth:`flush` / :meth:`close`), in the order logged:
        the same recording either way. False encodes in :meth:`log_stereo`.
    """

    def __init__(
        self,
        path: str | Path,
        *,
        application_id: str = APPLICATION_ID,
        recording_id: str | None = None,
        world_name: str | None = None,
        seed: int | None = None,
        jpeg_quality: int = 80,
        flush_interval_s: float = 1.0,
        blueprint: Any = None,
        task: str | None = None,
        name: str | None = None,
        properties: Mapping[str, Any] | None = None,
        live: LiveViewer | None = None,
        compact: bool = True,
        graph: TreeViewParams | None = None,
        encode_in_thread: bool = True,
    ) -> None:
        if not 1 <= int(jpeg_quality) <= 100:
            raise ValueError(f"jpeg_quality: expected 1..100, got {jpeg_quality}")
        if flush_interval_s <= 0:
            raise ValueError(f"flush_interval_s: expected > 0, got {flush_interval_s}")
        self.path = Path(path)
        self.partial_path = partial_path_for(self.path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        if recording_id is None and world_name is not None:
            recording_id = recording_id_for(world_name, seed)
        self.recording_id = recording_id
        self.jpeg_quality = int(jpeg_quality)
        self.flush_interval_s = float(flush_interval_s)
        self.task = task
        self.compact = bool(compact)
        self.graph = graph if graph is not None else TreeViewParams()
        self._lock = threading.RLock()
        self._closed = False
        self._tick: int | None = None
        self._sim_s: float | None = None
        self._stereo_sim_s: float | None = None  # when the cameras' images were last logged
        self._encoder = ThreadPoolExecutor(max_workers=1, thread_name_prefix="jpeg") if encode_in_thread else None
        # (entity path, tick, sim_s, encoded image) logged at the next drain, oldest first
        self._pending_images: list[tuple[str, int | None, float | None, Future]] = []
        self._tick_period_s: float | None = None
        self._last_flush = time.monotonic()
        # rows sent as columns at the next flush (see "Batching" above): per Scalars entity (tick, sim_s, values);
        # the joint transforms (tick, sim_s, joint names, values); /bt/stats (tick, sim_s, fields)
        self._scalar_rows: dict[str, list[tuple[int, float, NDArray[np.float64]]]] = {}
        self._joint_rows: list[tuple[int, float, list[str], list[float]]] = []
        self._stats_rows: list[tuple[int, float, dict[str, Any]]] = []
        self._object_rows: dict[str, list[tuple[int, float, NDArray[np.float64]]]] = {}  # per object: (tick, sim_s, pose)
        self._buffered = 0

        self._rec = rr.RecordingStream(
            application_id, recording_id=recording_id, make_default=False, make_thread_default=False
        )
        self._blueprint = blueprint
        self._live = live is not None and bool(live.spawn or live.connect)
        sinks: list[Any] = [rr.FileSink(str(self.partial_path))]  # renamed to path on close
        if live is not None and (live.spawn or live.connect):
            if live.spawn:
                self._rec.spawn(port=live.port, connect=False)
            sinks.append(rr.GrpcSink(live.url))
        self._rec.set_sinks(*sinks, default_blueprint=self._make_blueprint())
        self._rec.send_recording_name(name or " ".join(p for p in (world_name, f"({task})" if task else None) if p) or "xperience")
        props = {"task": task, "seed": None if seed is None else int(seed), **(properties or {})}
        props = {k: (v if isinstance(v, (int, float)) else str(v)) for k, v in props.items() if v not in (None, "")}
        if props:
            self._rec.send_property("run", rr.AnyValues(**props))

        # classes of the annotation context beyond the fixed ones (label -> id)
        self._extra_classes: dict[str, int] = {}
        self._rec.log("/", rr.AnnotationContext(annotation_classes()), static=True)
        # robot
        self._urdf_tree: Any = None
        self._urdf_joints: dict[str, Any] = {}
        self._joints_path = "/world/robot/joints"
        self._metric_joint_order: list[str] = []
        self._metric_names_dirty = False
        self._last_joint_values: dict[str, float] = {}
        self.robot_root_path: str | None = None
        self.robot_root_frame: str | None = None
        # objects
        self._object_shapes: dict[str, ObjectShape] = {}
        self._object_poses: dict[str, NDArray[np.float64]] = {}
        # cameras
        self._pinholes: dict[str, tuple] = {}
        # tree
        self._node_keys: dict[Any, str] = {}
        self._node_status: dict[str, str] = {}
        self._node_names: dict[str, str] = {}
        self._graph_signature: tuple | None = None
        self._key_width: int | None = None
        self._root_key: str | None = None
        # the tree's tick times: count, sum and max (running, so a tick's statistics cost the same at tick 10 and 10 000)
        self._tick_count = 0
        self._tick_ms_sum = 0.0
        self._tick_ms_max = -np.inf
        self._tree_name: str | None = None
        self._label_right = 0.0
        # blackboard: key -> (last value object, its summary)
        self._blackboard: dict[str, tuple[Any, str]] = {}
        # key -> a copy of the array value last summarised (an array changed in place is told by comparing with it,
        # cheaper than summarising it again every tick: the same summaries, so the same rows)
        self._blackboard_arrays: dict[str, NDArray[Any]] = {}

    def _make_blueprint(self) -> Any:
        if self._blueprint is not None:
            return self._blueprint
        return task_blueprint(self.task) if self.task is not None else default_blueprint()

    # ------------------------------------------------------------------ lifecycle

    @property
    def stream(self) -> rr.RecordingStream:
        """The underlying recording stream (for logging something this class has no call for)."""
        return self._rec

    @property
    def closed(self) -> bool:
        return self._closed

    def __enter__(self) -> "RerunRecorder":
        return self

    def __exit__(self, exc_type: Any, exc: Any, tb: Any) -> None:
        if exc is not None and not isinstance(exc, (KeyboardInterrupt, SystemExit)):
            self.log_text("run", f"aborted by {type(exc).__name__}: {exc}", level="ERROR")
        self.close()

    def _flush_stream(self, timeout_s: float) -> None:
        """``RecordingStream.flush``, its file writer's failure (no space, file too large) as an OSError naming the file."""
        try:
            self._rec.flush(timeout_sec=timeout_s)
        except RuntimeError as error:  # rerun 0.41: "File-writer thread shut down prematurely"
            if self._live and "file" not in str(error).lower():  # the live viewer's sink: the file sink keeps going
                print(f"warning: recording {self.path}: {error}", file=sys.stderr)
                return
            _ABANDONED.append(self._rec)
            raise OSError(errno.EIO, f"the disk is full or the file too large (rerun: {error})", str(self.partial_path)) from None

    def flush(self, blocking: bool = True, timeout_s: float = 10.0) -> None:
        """Push everything logged so far to the file; ``blocking=False`` only starts the flush.

        Raises
        ------
        OSError
            ``EIO`` if the file cannot be written (the recorder is closed then; the ``.part`` file keeps what was written).
        """
        with self._lock:
            if self._closed:
                return
            self._log_encoded_images(restore_time=True)
            self._send_buffered()
            try:
                self._flush_stream(timeout_s if blocking else 0.0)
            except OSError:
                self._closed = True
                raise
            self._last_flush = time.monotonic()

    def close(self, timeout_s: float = 10.0, compact_timeout_s: float = 120.0) -> None:
        """Finish the status lanes, flush and finalise the file (footer written), rename it from
        ``<path>.part`` to ``path``, then compact it.

        Idempotent; later logging calls do nothing. Compaction (``rerun rrd optimize`` into a
        temporary file, then an atomic rename) keeps the uncompacted file when the CLI fails.

        Raises
        ------
        OSError
            If the file cannot be written or renamed; the ``.part`` file stays with what was written.
        """
        with self._lock:
            if self._closed:
                return
            try:
                self._log_encoded_images(restore_time=True)
                self._send_buffered()
                self._finish_lanes()
            finally:
                if self._encoder is not None:
                    self._encoder.shutdown(wait=True)
                self._closed = True
                self._flush_stream(timeout_s)  # on failure no disconnect: it waits forever for the dead writer (rerun 0.41)
                self._rec.disconnect()
            if self.partial_path.exists():
                os.replace(self.partial_path, self.path)
            if self.compact and self.path.exists():
                compact_recording(self.path, timeout_s=compact_timeout_s)

    def _finish_lanes(self) -> None:
        """Repeat every node's last status one tick after the last one, so a status reached on the
        last tick (the root's SUCCESS) gets a visible width in the lanes and the graph."""
        if not self._node_status or self._tick is None or self._sim_s is None:
            return
        period = self._tick_period_s or 0.0
        self._set_stream_time(self._tick + 1, self._sim_s + period)
        for key, status in self._node_status.items():
            self._rec.log(f"/bt/status/{key}", rr.StateChange(state=status))

    def __del__(self) -> None:  # a forgotten close() still yields a valid file
        try:
            self.close()
        except Exception:
            pass

    # ------------------------------------------------------------------ batched rows

    def _buffer_scalars(self, path: str, values: Sequence[float]) -> None:
        """One row of the Scalars entity ``path`` (one value per series) at the current time, sent at the next flush."""
        if self._closed:
            return
        if not self._timed:  # no time set yet: the stream's own (none) as for any log call
            self._log(path, rr.Scalars(np.asarray(values, dtype=float)))
            return
        self._scalar_rows.setdefault(path, []).append((self._tick, self._sim_s, np.asarray(values, dtype=float)))
        self._count_buffered(1)

    @property
    def _timed(self) -> bool:
        """Whether both timelines are set: rows are buffered then, else logged at once (on no timeline)."""
        return self._tick is not None and self._sim_s is not None

    def _count_buffered(self, rows: int) -> None:
        self._buffered += rows
        if self._buffered >= MAX_BUFFERED_ROWS:
            self._send_buffered()

    def _send_buffered(self) -> None:
        """Send the buffered rows, one ``send_columns`` per entity, each row at the time it was logged at."""
        scalar_rows, self._scalar_rows = self._scalar_rows, {}
        joint_rows, self._joint_rows = self._joint_rows, []
        stats_rows, self._stats_rows = self._stats_rows, []
        object_rows, self._object_rows = self._object_rows, {}
        self._buffered = 0
        for path, poses in object_rows.items():
            matrices = np.array([pose for _, _, pose in poses])
            self._rec.send_columns(path, indexes=_row_times(poses),
                                   columns=rr.Transform3D.columns(translation=matrices[:, :3, 3], mat3x3=matrices[:, :3, :3]))
        for path, rows in scalar_rows.items():
            lengths = [len(v) for _, _, v in rows]
            self._rec.send_columns(path, indexes=_row_times(rows),
                                   columns=rr.Scalars.columns(scalars=np.concatenate([v for _, _, v in rows])).partition(lengths))
        if joint_rows:
            self._send_joint_rows(joint_rows)
        if stats_rows:
            fields = {key: [row[2][key] for row in stats_rows] for key in stats_rows[0][2]}
            self._rec.send_columns("/bt/stats", indexes=_row_times(stats_rows),
                                   columns=rr.AnyValues.columns(**fields))

    def _send_joint_rows(self, joint_rows: list[tuple[Any, Any, list[str], list[float]]], timed: bool = True) -> None:
        """One ``Transform3D`` row per moved joint and tick (parent/child = its URDF link frames, computed by
        ``UrdfTree.compute_joint_transform_batches`` for every buffered tick at once) at ``/world/robot/joints``."""
        batch = self._urdf_tree.compute_joint_transform_batches(
            pa.array([names for _, _, names, _ in joint_rows], type=pa.list_(pa.string())),
            pa.array([values for _, _, _, values in joint_rows], type=pa.list_(pa.float64())),
            clamp=False,
        )
        rows = batch.flatten()  # StructArray, one entry per moved joint and tick, tick by tick
        n = len(rows)
        counts = [len(names) for _, _, names, _ in joint_rows]
        self._rec.send_columns(
            self._joints_path,
            indexes=_time_columns(np.repeat([r[0] for r in joint_rows], counts), np.repeat([r[1] for r in joint_rows], counts))
            if timed else [],
            columns=rr.Transform3D.columns(
                translation=rows.field("translation").flatten().to_numpy(zero_copy_only=False).reshape(n, 3),
                quaternion=rows.field("quaternion").flatten().to_numpy(zero_copy_only=False).reshape(n, 4),
                parent_frame=rows.field("parent_frame").to_pylist(),
                child_frame=rows.field("child_frame").to_pylist(),
            ),
        )

    # ------------------------------------------------------------------ time

    def set_time(self, tick: int, sim_s: float) -> None:
        """Set both timelines for what follows; flushes (non-blocking) every ``flush_interval_s``."""
        if self._closed:
            return
        self._log_encoded_images(restore_time=False)  # the new time is set below
        if self._tick is not None and self._sim_s is not None and int(tick) > self._tick:
            self._tick_period_s = (float(sim_s) - self._sim_s) / (int(tick) - self._tick)
        self._tick = int(tick)
        self._sim_s = float(sim_s)
        self._set_stream_time(self._tick, self._sim_s)
        if time.monotonic() - self._last_flush >= self.flush_interval_s:
            self.flush(blocking=False)

    def _log(self, path: str, *archetypes: Any, static: bool = False) -> None:
        if self._closed:
            return
        self._rec.log(path, *archetypes, static=static)

    def _set_stream_time(self, tick: int | None, sim_s: float | None) -> None:
        if tick is not None:
            self._rec.set_time("tick", sequence=tick)
        if sim_s is not None:
            self._rec.set_time("sim_time", duration=sim_s)

    def _log_encoded_images(self, restore_time: bool) -> None:
        """Log the images the encoder thread was given, each at the time it was logged at, oldest first; waits for any
        still being encoded (never for wall time: the same rows whenever the encoder finished)."""
        if not self._pending_images:
            return
        pending, self._pending_images = self._pending_images, []
        for path, tick, sim_s, encoded in pending:
            self._set_stream_time(tick, sim_s)
            self._log(path, encoded.result())
        if restore_time:
            self._set_stream_time(self._tick, self._sim_s)

    # ------------------------------------------------------------------ robot

    def log_robot_model(
        self,
        urdf_path: str | Path,
        *,
        base_pose: ArrayLike | None = None,
        entity_path: str = "/world/robot",
    ) -> list[str]:
        """Import a URDF statically under ``entity_path`` and attach its root link there.

        Rerun 0.41's importer logs meshes at ``<entity_path>/<robot>/{visual,collision}_geometries/
        <link>/...``, each entity bound to a named frame equal to the link's name, and every joint's
        origin as a static transform between link frames at ``/tf_static``. We attach the root
        link's frame to the entity frame ``tf#<entity_path>`` (pose ``base_pose``, default identity)
        and :meth:`log_robot_state` moves each non-fixed joint with a frame-to-frame transform row
        at ``<entity_path>/joints``. Only the visual geometry is imported (the collision meshes are
        never shown, so they are not stored). Returns the movable joint names.
        """
        urdf_path = Path(urdf_path)
        if not urdf_path.is_file():
            raise FileNotFoundError(f"URDF not found: {urdf_path}")
        if self._closed:
            return []
        entity_path = "/" + sanitize_path(entity_path)
        tree = rr.urdf.UrdfTree.from_file_path(urdf_path)
        root = tree.root_link().name
        # log_file_from_path resolves meshes relative to the file and parses the prefix as a path
        # (UrdfTree.from_file_path(entity_path_prefix=...) escapes it into a single part in 0.41).
        with _visual_only_urdf(urdf_path) as visual_urdf:
            self._rec.log_file_from_path(visual_urdf, entity_path_prefix=entity_path.lstrip("/"), static=True)
            self._rec.flush(timeout_sec=30.0)  # the loader reads the temporary file: let it finish first
        pose = np.eye(4) if base_pose is None else _check_pose(base_pose, "base_pose")
        self._log(
            f"{entity_path}/root",
            _transform(pose, parent_frame=f"tf#{entity_path}", child_frame=root),
            static=True,
        )
        self._urdf_tree = tree
        self.robot_root_path = f"{entity_path}/{tree.name}"
        self.robot_root_frame = root
        self._urdf_joints = {j.name: j for j in tree.joints() if j.joint_type != "fixed"}
        self._joints_path = f"{entity_path}/joints"
        self._last_joint_values = {}
        return list(self._urdf_joints)

    def log_robot_state(
        self,
        joint_positions: Mapping[str, float],
        link_poses: Mapping[str, ArrayLike] | None = None,
        *,
        metrics: bool = True,
    ) -> None:
        """Move the imported model to ``joint_positions`` (rad or m, by URDF joint name).

        The joints whose value changed (by more than 1e-9) since last logged get one
        ``Transform3D`` row each (parent/child = their URDF link frames, computed by
        ``UrdfTree.compute_joint_transform_batches``) at ``/world/robot/joints``, sent with the
        other buffered rows (see "Batching" in the module docstring). All values are also plotted as one multi-series entity
        ``/metrics/joints/position`` (series named by joint; names the URDF lacks included).
        ``link_poses`` is accepted for callers that have it and ignored: the joint transforms
        already place every link.
        """
        del link_poses
        if self._closed:
            return
        values = {str(n): float(v) for n, v in joint_positions.items()}
        moved = [
            n
            for n, v in values.items()
            if n in self._urdf_joints and abs(v - self._last_joint_values.get(n, np.inf)) > 1e-9
        ]
        if moved:
            row = (self._tick, self._sim_s, moved, [values[n] for n in moved])
            if not self._timed:  # no time set yet: sent now, on no timeline, as before any tick
                self._send_joint_rows([row], timed=False)
            else:
                self._joint_rows.append(row)
                self._count_buffered(len(moved))
            for name in moved:
                self._last_joint_values[name] = values[name]
        if metrics and values:
            for name in values:
                if name not in self._metric_joint_order:
                    self._metric_joint_order.append(name)
                    self._metric_names_dirty = True
            if self._metric_names_dirty:
                self._log(
                    "/metrics/joints/position",
                    rr.SeriesLines(names=list(self._metric_joint_order)),
                    static=True,
                )
                self._metric_names_dirty = False
            self._buffer_scalars("/metrics/joints/position", [values.get(n, np.nan) for n in self._metric_joint_order])

    # ------------------------------------------------------------------ objects

    def log_objects(
        self, poses: Mapping[str, ArrayLike], shapes: Mapping[str, ObjectShape] | None = None
    ) -> None:
        """Object geometry (static, first time a shape is given) and poses (when changed) at
        ``/world/objects/<name>``; poses are (4, 4) in the world/base frame."""
        if self._closed:
            return
        for name, shape in (shapes or {}).items():
            if self._object_shapes.get(name) != shape:
                self._log(f"/world/objects/{sanitize_path(name)}", shape.archetype(), static=True)
                self._object_shapes[name] = shape
        for name, pose in poses.items():
            pose = _check_pose(pose, f"pose of {name!r}")
            last = self._object_poses.get(name)
            if last is not None and float(np.max(np.abs(last - pose))) <= 1e-7:  # np.allclose(rtol=0, atol=1e-7), 10x cheaper
                continue
            path = f"/world/objects/{sanitize_path(name)}"
            if not self._timed:
                self._log(path, _transform(pose))
            else:
                self._object_rows.setdefault(path, []).append((self._tick, self._sim_s, pose.copy()))
                self._count_buffered(1)
            self._object_poses[name] = pose.copy()

    # ------------------------------------------------------------------ behaviour tree

    def log_tree(self, root: Any) -> None:
        """Log a py_trees tree: ``/bt/graph`` (when structure or a status changed), the status lane
        ``/bt/status/<NN>_<node>`` of each node whose status changed, and one ``/log/bt`` line per change.

        The graph is an indented tree (one row per node in pre-order, one column per depth): status
        as the colour of each node's circle, its name as a label beside it (``/bt/graph/labels``), a
        legend of the colours at ``/bt/legend``. A node turning FAILURE logs at WARN (its parent may
        recover), the root's FAILURE at ERROR.
        """
        if self._closed:
            return
        nodes, edges, depth = self._walk(root)
        if self._root_key is None and nodes:
            self._root_key = nodes[0][0]
            self._tree_name = str(root.name)
        statuses = {key: node.status.name if node.status is not None else "INVALID" for key, node in nodes}
        changed: list[tuple[str, str, str, str]] = []
        for key, node in nodes:
            status = statuses[key]
            prev = self._node_status.get(key)
            if prev == status:
                continue
            path = f"/bt/status/{key}"
            if prev is None:
                self._log(
                    path,
                    rr.StateConfiguration(
                        values=list(STATUS_COLORS),
                        labels=list(STATUS_COLORS),
                        colors=np.array(list(STATUS_COLORS.values()), dtype=np.uint32),
                    ),
                    static=True,
                )
            self._log(path, rr.StateChange(state=status))
            self._node_status[key] = status
            changed.append((key, node.name, prev or "INVALID", status))
        for key, name, prev, status in changed:
            if prev != status:
                level = "INFO"
                if status == "FAILURE":
                    level = "ERROR" if key == self._root_key else "WARN"
                self._log("/log/bt", rr.TextLog(f"{name}: {prev} -> {status}", level=level))
        signature = (tuple(k for k, _ in nodes), tuple(edges), tuple(statuses[k] for k, _ in nodes))
        if signature != self._graph_signature:
            first = self._graph_signature is None or self._graph_signature[:2] != signature[:2]
            self._graph_signature = signature
            keys = [k for k, _ in nodes]
            colors = np.array([STATUS_COLORS.get(statuses[k], STATUS_COLORS["INVALID"]) for k in keys], dtype=np.uint32)
            if first:  # structure: positions, edges, labels; later only the colours change
                names = [str(node.name) for _, node in nodes]
                positions = _indented_layout(keys, depth, self.graph)
                self._log(
                    "/bt/graph",
                    rr.GraphNodes(node_ids=keys, labels=names, positions=positions, colors=colors,
                                  radii=np.full(len(keys), self.graph.node_radius), show_labels=False),
                    rr.GraphEdges(edges=edges or [], graph_type="directed"),
                )
                labels = _label_positions(positions, names, self.graph)
                self._label_right = float(max((x + len(n) * self.graph.char_width / 2 for (x, _), n in zip(labels, names)), default=0.0))
                self._log("/bt/graph/labels", rr.GraphNodes(
                    node_ids=[f"{k}:label" for k in keys], labels=names, show_labels=True, positions=labels))
                self._log_legend(positions)
            else:
                self._log("/bt/graph", rr.GraphNodes.from_fields(node_ids=keys, colors=colors))

    def _log_legend(self, positions: NDArray[np.float64]) -> None:
        """Circles of the four status colours with their names, right of the tree."""
        g = self.graph
        names = list(STATUS_COLORS)
        x0 = float(self._label_right) + g.legend_offset
        circles = np.array([[x0, i * g.row] for i in range(len(names))])
        self._log("/bt/legend", rr.GraphNodes(
            node_ids=[f"legend:{n}" for n in names], labels=names, positions=circles,
            colors=np.array(list(STATUS_COLORS.values()), dtype=np.uint32), radii=np.full(len(names), g.node_radius),
            show_labels=False))
        self._log("/bt/legend/labels", rr.GraphNodes(
            node_ids=[f"legend:{n}:label" for n in names], labels=names, show_labels=True,
            positions=_label_positions(circles, names, g)))

    def log_tick_time(self, tick_ms: float) -> None:
        """The tree's tick duration: ``/metrics/timing/tick_ms`` and the running statistics of the
        tree at ``/bt/stats`` (ticks, mean and max tick time, ms)."""
        if self._closed:
            return
        tick_ms = float(tick_ms)
        self._tick_count += 1
        self._tick_ms_sum += tick_ms
        self._tick_ms_max = max(self._tick_ms_max, tick_ms)
        self._buffer_scalars("/metrics/timing/tick_ms", [tick_ms])
        stats = dict(tree=self._tree_name or "", ticks=self._tick_count, tick_ms=tick_ms,
                     mean_tick_ms=self._tick_ms_sum / self._tick_count, max_tick_ms=self._tick_ms_max)
        if not self._timed:
            self._log("/bt/stats", rr.AnyValues(**stats))
            return
        self._stats_rows.append((self._tick, self._sim_s, stats))
        self._count_buffered(1)

    def log_blackboard(self, storage: Mapping[str, Any]) -> None:
        """The blackboard keys whose value changed since the last call, one ``/bt/blackboard``
        entry (``key = summary`` lines) per call that saw a change."""
        if self._closed:
            return
        lines = []
        for key in sorted(storage):
            value = storage[key]
            last = self._blackboard.get(key)
            if last is not None and last[0] is value and not _mutable(value):
                continue
            if last is not None and last[0] is value and isinstance(value, np.ndarray):
                kept = self._blackboard_arrays.get(key)
                if kept is not None and kept.dtype == value.dtype and np.array_equal(kept, value):
                    continue  # unchanged in place: its summary (a function of shape, dtype and values) is the same
            summary = _summarize(value, self.graph.summary_chars)
            if isinstance(value, np.ndarray):
                self._blackboard_arrays[key] = value.copy()
            else:
                self._blackboard_arrays.pop(key, None)
            if last is not None and last[0] is value and last[1] == summary:
                continue
            self._blackboard[key] = (value, summary)
            lines.append(f"{key} = {summary}")
        gone = [key for key in self._blackboard if key not in storage]
        for key in gone:
            del self._blackboard[key]
            self._blackboard_arrays.pop(key, None)
            lines.append(f"{key} (removed)")
        if lines:
            self._log("/bt/blackboard", rr.TextLog("\n".join(lines), level="DEBUG"))

    def _walk(self, root: Any) -> tuple[list[tuple[str, Any]], list[tuple[str, str]], dict[str, int]]:
        """Pre-order nodes as (unique sanitised key, node), parent->child edges and depths."""
        nodes: list[tuple[str, Any]] = []
        edges: list[tuple[str, str]] = []
        depth: dict[str, int] = {}
        # the node count only sizes the keys' padding, fixed by the first tree: not counted again every tick
        count = 0 if self._key_width is not None else sum(1 for _ in root.iterate()) if hasattr(root, "iterate") else 1
        stack: list[tuple[Any, str | None, int]] = [(root, None, 0)]
        known = self._node_keys
        while stack:
            node, parent, d = stack.pop()
            key = known.get(getattr(node, "id", None) or id(node)) or self._node_key(node, len(nodes), count)
            nodes.append((key, node))
            depth[key] = d
            if parent is not None:
                edges.append((parent, key))
            children = getattr(node, "children", None)
            if children:
                stack.extend((child, key, d + 1) for child in reversed(children))
        return nodes, edges, depth

    def _node_key(self, node: Any, index: int, count: int) -> str:
        """``<NN>_<name>``: NN the node's pre-order index when first seen (zero-padded to the first
        tree's size), so the status lanes, sorted by path, come in tree order."""
        ident = getattr(node, "id", None) or id(node)
        key = self._node_keys.get(ident)
        if key is None:
            if self._key_width is None:
                self._key_width = max(2, len(str(count - 1)))
            base = sanitize_path(str(node.name).replace("/", "_")) if str(node.name).strip("/ ") else "node"
            index = max(index, len(self._node_keys))
            taken = set(self._node_keys.values())
            key = f"{index:0{self._key_width}d}_{base}"
            while key in taken:
                index += 1
                key = f"{index:0{self._key_width}d}_{base}"
            self._node_keys[ident] = key
        return key

    # ------------------------------------------------------------------ Recorder protocol

    def log_stereo(self, frame: StereoFrame) -> None:
        """The cameras as pinholes (RDF) with their poses at ``/world/camera/{left,right}`` and their
        JPEG images below them at ``/world/camera/{left,right}/image``, so each image shows inside its
        frustum in 3-D and the 2-D features project onto it."""
        if self._closed:
            return
        self._stereo_sim_s = self._sim_s
        cal = frame.calibration
        k = cal.intrinsics
        right2left = np.eye(4)
        right2left[0, 3] = cal.baseline_m
        for side, image, pose in (
            ("left", frame.left, cal.left2base),
            ("right", frame.right, cal.left2base @ right2left),
        ):
            cam = f"/world/camera/{side}"
            key = (k.width, k.height, k.fx, k.fy, k.cx, k.cy)
            if self._pinholes.get(side) != key:
                self._log(
                    cam,
                    rr.Pinhole(
                        image_from_camera=k.matrix,
                        resolution=[k.width, k.height],
                        camera_xyz=rr.ViewCoordinates.RDF,
                        image_plane_distance=0.1,
                    ),
                )
                self._pinholes[side] = key
            self._log(cam, _transform(np.asarray(pose, dtype=float)))
            if self._encoder is None:
                self._log(f"{cam}/image", _jpeg(image, self.jpeg_quality))
            else:  # a copy: the caller may reuse its array before the thread reads it
                encoded = self._encoder.submit(_jpeg, np.array(image, order="C"), self.jpeg_quality)
                self._pending_images.append((f"{cam}/image", self._tick, self._sim_s, encoded))

    def images_age_s(self) -> float:
        """Simulated time since the cameras' images were last logged, s (infinite before the first)."""
        if self._stereo_sim_s is None or self._sim_s is None:
            return float("inf")
        return self._sim_s - self._stereo_sim_s

    def class_ids(self, labels: Sequence[str]) -> NDArray[np.uint16] | None:
        """Class ids of ``labels`` in the annotation context (a new label gets the next free id and
        the context is logged again with it)."""
        if not labels:
            return None
        ids = []
        for label in labels:
            if label in POINT_CLASSES:
                ids.append(POINT_CLASSES[label][0])
                continue
            match = _HYPOTHESIS_LABEL.fullmatch(label)
            if match is not None and int(match.group(1)) < HYPOTHESIS_CLASSES:
                ids.append(HYPOTHESIS_CLASS_BASE + int(match.group(1)))
                continue
            if label not in self._extra_classes:
                self._extra_classes[label] = _FIRST_DYNAMIC_CLASS + len(self._extra_classes)
                self._log("/", rr.AnnotationContext(annotation_classes(self._extra_classes)), static=True)
            ids.append(self._extra_classes[label])
        return np.array(ids, dtype=np.uint16)

    def log_image_features(self, camera: str, features: ImageFeatures) -> None:
        """2-D points at ``/world/camera/<camera>/features`` (on the image), classed by label,
        radii in UI points so they stay visible at any zoom."""
        if self._closed:
            return
        uv = np.asarray(features.uv, dtype=float).reshape(-1, 2)
        labels = _check_labels(list(features.labels), len(uv))
        self._log(
            f"/world/camera/{sanitize_path(camera)}/features",
            rr.Points2D(uv, class_ids=self.class_ids(labels), radii=rr.Radius.ui_points(self.graph.point_radius_ui), show_labels=False),
        )

    def log_points(self, path: str, points_base: NDArray[np.float64], labels: Sequence[str] = ()) -> None:
        """3-D points (n, 3) in the base frame at ``/world/<path>``, classed by label."""
        if self._closed:
            return
        pts = np.asarray(points_base, dtype=float).reshape(-1, 3)
        labels = _check_labels(list(labels), len(pts))
        self._log(
            f"/world/{sanitize_path(path)}",
            rr.Points3D(pts, class_ids=self.class_ids(labels), radii=self.graph.point_radius_m, show_labels=False),
        )

    def log_table(self, centre_xy: Sequence[float], size_xy: Sequence[float], height_m: float, thickness_m: float,
                  color: Sequence[float]) -> None:
        """The table top as a static solid box at ``/world/table`` (its top surface at ``height_m``)."""
        if self._closed:
            return
        self._log(
            "/world/table",
            rr.Boxes3D(centers=[[float(centre_xy[0]), float(centre_xy[1]), float(height_m) - float(thickness_m) / 2.0]],
                       half_sizes=[[float(size_xy[0]) / 2.0, float(size_xy[1]) / 2.0, float(thickness_m) / 2.0]],
                       colors=np.array([_rgb_to_u32(color)], dtype=np.uint32), fill_mode="solid"),
            static=True,
        )

    def log_scalar(self, name: str, value: float) -> None:
        """One sample of ``/metrics/<name>``."""
        self._buffer_scalars(f"/metrics/{sanitize_path(name)}", [float(value)])

    def log_text(self, path: str, text: str, level: str = "INFO") -> None:
        """A line of ``/log/<path>`` (levels: TRACE, DEBUG, INFO, WARN, ERROR, CRITICAL)."""
        self._log(f"/log/{sanitize_path(path)}", rr.TextLog(str(text), level=str(level).upper()))

    def log_arrows(self, path: str, origins_base: ArrayLike, vectors_base: ArrayLike) -> None:
        """Arrows (n, 3) from ``origins_base`` along ``vectors_base`` at ``/world/<path>`` (e.g. an estimated motion)."""
        origins = np.asarray(origins_base, dtype=float).reshape(-1, 3)
        vectors = np.asarray(vectors_base, dtype=float).reshape(-1, 3)
        colors = np.full(len(origins), 0xFF8C00FF, np.uint32)
        self._log(f"/world/{sanitize_path(path)}", rr.Arrows3D(origins=origins, vectors=vectors, colors=colors))

    def log_histogram(self, name: str, values: ArrayLike) -> None:
        """A bar chart at ``/histograms/<name>`` (``accumulated``, ``snapshot``, ``color``); its
        abscissa is the word (or colour bin) index."""
        values = np.asarray(values, dtype=float).ravel()
        self._log(f"/histograms/{sanitize_path(name)}", rr.BarChart(values, abscissa=np.arange(len(values), dtype=np.int64)))


def _time_columns(ticks: Sequence[int], sim_s: Sequence[float]) -> list[Any]:
    """The ``tick`` and ``sim_time`` index columns of rows logged at those times."""
    return [rr.TimeColumn("tick", sequence=np.asarray(ticks, dtype=np.int64)),
            rr.TimeColumn("sim_time", duration=np.asarray(sim_s, dtype=float))]


def _row_times(rows: Sequence[tuple[Any, ...]]) -> list[Any]:
    """The index columns of buffered rows, each (tick, sim_s, ...)."""
    return _time_columns([r[0] for r in rows], [r[1] for r in rows])


def _indented_layout(keys: Sequence[str], depth: Mapping[str, int], g: "TreeViewParams") -> NDArray[np.float64]:
    """Positions (n, 2) of an indented tree: row i for the i-th node in pre-order, column = depth
    (y grows downwards, as in the graph view). Compact, so the names stay readable at the view's
    default zoom."""
    return np.array([[depth.get(k, 0) * g.indent, i * g.row] for i, k in enumerate(keys)], dtype=float)


def _label_positions(circles: NDArray[np.float64], names: Sequence[str], g: "TreeViewParams") -> NDArray[np.float64]:
    """Centres of text labels placed right of their circles (a text node is drawn centred on its position)."""
    widths = np.array([len(n) * g.char_width for n in names], dtype=float)
    out = np.asarray(circles, dtype=float).copy().reshape(-1, 2)
    out[:, 0] += g.node_radius + g.label_gap + widths / 2.0
    return out


def _mutable(value: Any) -> bool:
    """Whether a blackboard value may change in place (then its summary decides whether it changed)."""
    return isinstance(value, (list, dict, set, np.ndarray)) or hasattr(value, "__dict__")


def _summarize(value: Any, limit: int) -> str:
    """A short text for a blackboard value: scalars and strings as they are, arrays by shape, containers by length."""
    if value is None or isinstance(value, (bool, int, float, str)):
        text = repr(value)
    elif isinstance(value, np.ndarray):
        text = f"array{tuple(value.shape)} {value.dtype}" if value.size > 6 else np.array2string(value, precision=3)
    elif isinstance(value, (list, tuple, set, dict)):
        text = f"{type(value).__name__} of {len(value)}"
        if isinstance(value, (list, tuple)) and value and isinstance(value[-1], (bool, int, float, str)):
            text += f", last {value[-1]!r}"
    elif hasattr(value, "value") and isinstance(getattr(value, "value"), (str, int)):  # enums
        text = str(value.value)
    else:
        fields = getattr(value, "__dataclass_fields__", None)
        text = type(value).__name__ + (f"({', '.join(list(fields)[:4])}{', ...' if len(fields) > 4 else ''})" if fields else "")
    return text if len(text) <= limit else text[: limit - 1] + "…"
