"""The Rerun recorder: one ``.rrd`` file per run, written through an explicit ``rr.RecordingStream``.

Implements :class:`behaviours.ports.Recorder` plus the calls the runner makes every tick
(``set_time``, ``log_robot_state``, ``log_objects``, ``log_tree``). Entity paths and timelines
follow the Telemetry table of ``DESIGN.md``:

- timelines ``tick`` (sequence) and ``sim_time`` (duration, s), both set by :meth:`set_time`;
- ``/world/robot/...`` the URDF model; ``/world/robot/joints/<joint>`` its moving joint transforms;
- ``/world/objects/<name>``, ``/world/camera/{left,right}``, ``/world/<path>`` points;
- ``/camera/{left,right}/image`` JPEG images, ``/camera/<camera>/features`` 2-D points;
- ``/bt/graph``, ``/bt/status/<node>``, ``/log/bt``; ``/metrics/...``; ``/log/...``.

The recording never touches Rerun's global/default recording.

Closing. A file sink only gets its footer (and passes ``rerun rrd verify``) when the stream is
flushed and its sinks are closed: :meth:`close` does ``flush`` then ``disconnect``. It is idempotent
and safe to call from a shutdown path triggered by a signal (see :mod:`app.telemetry.signals`);
every logging call after it is a no-op. A SIGKILL can still not be survived, so the stream is also
flushed every ``flush_interval_s`` of wall time (1 s), so that a killed run loses at most that much.

Naming. The stream writes to ``<path>.part`` and :meth:`close` renames it to ``path``: a file at
``path`` is always a finished recording. A killed run leaves its ``.part`` file, which reads back
with ``rerun rrd verify --check-footers false``.
"""

from __future__ import annotations

import errno
import os
import re
import sys
import threading
import time
import uuid
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Iterable, Mapping, Sequence

import numpy as np
import pyarrow as pa
import rerun as rr
from numpy.typing import ArrayLike, NDArray

from app.telemetry.blueprint import default_blueprint
from behaviours.ports import ImageFeatures, StereoFrame

__all__ = [
    "APPLICATION_ID",
    "ObjectShape",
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

#: Colours of feature/point labels used by the perception behaviours; other labels get a
#: stable colour hashed from their name.
LABEL_COLORS: dict[str, int] = {
    "confirmed": 0x22C55EFF,
    "candidate": 0xFACC15FF,
    "rejected": 0xEF4444FF,
    "background": 0x9CA3AFFF,
    "object": 0x3B82F6FF,
    "unknown": 0xFFFFFFFF,
}

_PALETTE = np.array(
    [0x1F77B4FF, 0xFF7F0EFF, 0x2CA02CFF, 0xD62728FF, 0x9467BDFF, 0x8C564BFF, 0xE377C2FF, 0x17BECFFF, 0xBCBD22FF],
    dtype=np.uint32,
)

_UNSAFE = re.compile(r"[^A-Za-z0-9_\-]+")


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


def _label_colors(labels: Sequence[str], n: int) -> NDArray[np.uint32] | None:
    if len(labels) == 0:
        return None
    if len(labels) != n:
        raise ValueError(f"labels: expected {n} labels (one per point), got {len(labels)}")
    return np.array([_label_color(str(label)) for label in labels], dtype=np.uint32)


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


def _transform(pose: NDArray[np.float64], **kwargs: Any) -> rr.Transform3D:
    return rr.Transform3D(translation=pose[:3, 3], mat3x3=pose[:3, :3], **kwargs)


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
        Default blueprint sent with the file (default: :func:`default_blueprint`).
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
        self._lock = threading.RLock()
        self._closed = False
        self._tick: int | None = None
        self._sim_s: float | None = None
        self._last_flush = time.monotonic()

        self._rec = rr.RecordingStream(
            application_id, recording_id=recording_id, make_default=False, make_thread_default=False
        )
        self._rec.save(self.partial_path, default_blueprint=blueprint if blueprint is not None else default_blueprint())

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
        self._graph_signature: tuple | None = None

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
            try:
                self._flush_stream(timeout_s if blocking else 0.0)
            except OSError:
                self._closed = True
                raise
            self._last_flush = time.monotonic()

    def close(self, timeout_s: float = 10.0) -> None:
        """Flush and finalise the file (footer written), then rename it from ``<path>.part`` to ``path``.

        Idempotent; later logging calls do nothing.

        Raises
        ------
        OSError
            If the file cannot be written or renamed; the ``.part`` file stays with what was written.
        """
        with self._lock:
            if self._closed:
                return
            self._closed = True
            self._flush_stream(timeout_s)  # on failure no disconnect: it waits forever for the dead writer (rerun 0.41)
            self._rec.disconnect()
            if self.partial_path.exists():
                os.replace(self.partial_path, self.path)

    def __del__(self) -> None:  # a forgotten close() still yields a valid file
        try:
            self.close()
        except Exception:
            pass

    # ------------------------------------------------------------------ time

    def set_time(self, tick: int, sim_s: float) -> None:
        """Set both timelines for what follows; flushes (non-blocking) every ``flush_interval_s``."""
        if self._closed:
            return
        self._tick = int(tick)
        self._sim_s = float(sim_s)
        self._rec.set_time("tick", sequence=self._tick)
        self._rec.set_time("sim_time", duration=self._sim_s)
        if time.monotonic() - self._last_flush >= self.flush_interval_s:
            self.flush(blocking=False)

    def _log(self, path: str, *archetypes: Any, static: bool = False) -> None:
        if self._closed:
            return
        self._rec.log(path, *archetypes, static=static)

    # ------------------------------------------------------------------ robot

    def log_robot_model(
        self,
        urdf_path: str | Path,
        *,
        base_pose: ArrayLike | None = None,
        entity_path: str = "/world/robot",
        hide_collision: bool = True,
    ) -> list[str]:
        """Import a URDF statically under ``entity_path`` and attach its root link there.

        Rerun 0.41's importer logs meshes at ``<entity_path>/<robot>/{visual,collision}_geometries/
        <link>/...``, each entity bound to a named frame equal to the link's name, and every joint's
        origin as a static transform between link frames at ``/tf_static``. We attach the root
        link's frame to the entity frame ``tf#<entity_path>`` (pose ``base_pose``, default identity)
        and :meth:`log_robot_state` moves each non-fixed joint with a frame-to-frame transform row
        at ``<entity_path>/joints``. Returns the movable joint names.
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
        self._rec.log_file_from_path(urdf_path, entity_path_prefix=entity_path.lstrip("/"), static=True)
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
        if hide_collision:
            self._rec.send_blueprint(
                default_blueprint(hidden_paths=[f"{self.robot_root_path}/collision_geometries"]),
                make_active=True,
                make_default=True,
            )
        self._rec.flush(timeout_sec=30.0)  # let the loader finish before the first tick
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
        ``UrdfTree.compute_joint_transform_batches``) at ``/world/robot/joints``, in a single
        ``send_columns`` call. All values are also plotted as one multi-series entity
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
            batch = self._urdf_tree.compute_joint_transform_batches(
                pa.array([moved], type=pa.list_(pa.string())),
                pa.array([[values[n] for n in moved]], type=pa.list_(pa.float64())),
                clamp=False,
            )
            rows = batch.values  # StructArray, one entry per moved joint
            n = len(moved)
            translation = rows.field("translation").flatten().to_numpy(zero_copy_only=False).reshape(n, 3)
            quaternion = rows.field("quaternion").flatten().to_numpy(zero_copy_only=False).reshape(n, 4)
            indexes = []
            if self._tick is not None:
                indexes.append(rr.TimeColumn("tick", sequence=np.full(n, self._tick, dtype=np.int64)))
            if self._sim_s is not None:
                indexes.append(rr.TimeColumn("sim_time", duration=np.full(n, self._sim_s)))
            self._rec.send_columns(
                self._joints_path,
                indexes=indexes,
                columns=rr.Transform3D.columns(
                    translation=translation,
                    quaternion=quaternion,
                    parent_frame=rows.field("parent_frame").to_pylist(),
                    child_frame=rows.field("child_frame").to_pylist(),
                ),
            )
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
            self._log(
                "/metrics/joints/position",
                rr.Scalars(np.array([values.get(n, np.nan) for n in self._metric_joint_order])),
            )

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
            if last is not None and np.allclose(last, pose, rtol=0.0, atol=1e-7):
                continue
            self._log(f"/world/objects/{sanitize_path(name)}", _transform(pose))
            self._object_poses[name] = pose.copy()

    # ------------------------------------------------------------------ behaviour tree

    def log_tree(self, root: Any) -> None:
        """Log a py_trees tree: ``/bt/graph`` (when structure or a status changed), the status lane
        ``/bt/status/<node>`` of each node whose status changed, and one ``/log/bt`` line per change."""
        if self._closed:
            return
        nodes, edges, depth = self._walk(root)
        statuses = {key: node.status.name if node.status is not None else "INVALID" for key, node in nodes}
        changed: list[tuple[str, str, str]] = []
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
            changed.append((node.name, prev or "INVALID", status))
        tick = "-" if self._tick is None else str(self._tick)
        for name, prev, status in changed:
            if prev != status:
                level = "WARN" if status == "FAILURE" else "INFO"
                self._log("/log/bt", rr.TextLog(f"tick {tick}: {name} {prev} -> {status}", level=level))
        signature = (tuple(k for k, _ in nodes), tuple(edges), tuple(statuses[k] for k, _ in nodes))
        if signature != self._graph_signature:
            self._graph_signature = signature
            keys = [k for k, _ in nodes]
            positions = _tree_layout(keys, edges, depth)
            self._log(
                "/bt/graph",
                rr.GraphNodes(
                    node_ids=keys,
                    labels=[node.name for _, node in nodes],
                    positions=np.array([positions[k] for k in keys]),
                    colors=np.array([STATUS_COLORS.get(statuses[k], STATUS_COLORS["INVALID"]) for k in keys], dtype=np.uint32),
                    show_labels=True,
                ),
                rr.GraphEdges(edges=edges or [], graph_type="directed"),
            )

    def _walk(self, root: Any) -> tuple[list[tuple[str, Any]], list[tuple[str, str]], dict[str, int]]:
        """Pre-order nodes as (unique sanitised key, node), parent->child edges and depths."""
        nodes: list[tuple[str, Any]] = []
        edges: list[tuple[str, str]] = []
        depth: dict[str, int] = {}
        stack: list[tuple[Any, str | None, int]] = [(root, None, 0)]
        while stack:
            node, parent, d = stack.pop()
            key = self._node_key(node)
            nodes.append((key, node))
            depth[key] = d
            if parent is not None:
                edges.append((parent, key))
            for child in reversed(list(getattr(node, "children", ()) or ())):
                stack.append((child, key, d + 1))
        return nodes, edges, depth

    def _node_key(self, node: Any) -> str:
        ident = getattr(node, "id", None) or id(node)
        key = self._node_keys.get(ident)
        if key is None:
            base = sanitize_path(str(node.name).replace("/", "_")) if str(node.name).strip("/ ") else "node"
            taken = set(self._node_keys.values())
            key, n = base, 2
            while key in taken:
                key, n = f"{base}_{n}", n + 1
            self._node_keys[ident] = key
        return key

    # ------------------------------------------------------------------ Recorder protocol

    def log_stereo(self, frame: StereoFrame) -> None:
        """JPEG images at ``/camera/{left,right}/image``; the cameras as pinholes (RDF) with their
        poses at ``/world/camera/{left,right}``."""
        if self._closed:
            return
        cal = frame.calibration
        k = cal.intrinsics
        right2left = np.eye(4)
        right2left[0, 3] = cal.baseline_m
        for side, image, pose in (
            ("left", frame.left, cal.left2base),
            ("right", frame.right, cal.left2base @ right2left),
        ):
            self._log(f"/camera/{side}/image", rr.Image(np.ascontiguousarray(image)).compress(jpeg_quality=self.jpeg_quality))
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

    def log_image_features(self, camera: str, features: ImageFeatures) -> None:
        """2-D points at ``/camera/<camera>/features``, coloured by label."""
        if self._closed:
            return
        uv = np.asarray(features.uv, dtype=float).reshape(-1, 2)
        self._log(
            f"/camera/{sanitize_path(camera)}/features",
            rr.Points2D(uv, colors=_label_colors(list(features.labels), len(uv)), radii=2.5),
        )

    def log_points(self, path: str, points_base: NDArray[np.float64], labels: Sequence[str] = ()) -> None:
        """3-D points (n, 3) in the base frame at ``/world/<path>``, coloured by label."""
        if self._closed:
            return
        pts = np.asarray(points_base, dtype=float).reshape(-1, 3)
        self._log(
            f"/world/{sanitize_path(path)}",
            rr.Points3D(pts, colors=_label_colors(list(labels), len(pts)), radii=0.004),
        )

    def log_scalar(self, name: str, value: float) -> None:
        """One sample of ``/metrics/<name>``."""
        self._log(f"/metrics/{sanitize_path(name)}", rr.Scalars(float(value)))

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
        """A bar chart at ``/histograms/<name>`` (``accumulated``, ``snapshot``, ``color``)."""
        self._log(f"/histograms/{sanitize_path(name)}", rr.BarChart(np.asarray(values, dtype=float)))


def _tree_layout(
    keys: Iterable[str], edges: Sequence[tuple[str, str]], depth: Mapping[str, int], dx: float = 120.0, dy: float = 90.0
) -> dict[str, tuple[float, float]]:
    """Tidy-ish layout: leaves on consecutive columns in pre-order, parents centred over their
    children, one row per depth (y grows downwards, as in the graph view)."""
    keys = list(keys)
    children: dict[str, list[str]] = {k: [] for k in keys}
    for parent, child in edges:
        children[parent].append(child)
    x: dict[str, float] = {}
    next_leaf = 0.0

    def place(k: str) -> float:
        nonlocal next_leaf
        if not children[k]:
            x[k] = next_leaf
            next_leaf += 1.0
        else:
            xs = [place(c) for c in children[k]]
            x[k] = 0.5 * (xs[0] + xs[-1])
        return x[k]

    if keys:
        sys.setrecursionlimit(max(sys.getrecursionlimit(), 10 * len(keys) + 100))
        place(keys[0])
    return {k: (x.get(k, 0.0) * dx, depth.get(k, 0) * dy) for k in keys}
