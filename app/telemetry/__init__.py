"""Rerun telemetry: the recorder (behaviours.ports.Recorder), a blueprint per task, readback helpers."""

from app.telemetry.blueprint import TASKS, BlueprintParams, default_blueprint, task_blueprint, view_names
from app.telemetry.readback import read_chunks_by_entity, read_entity_paths, verify_recording
from app.telemetry.recorder import (
    APPLICATION_ID,
    LABEL_COLORS,
    POINT_CLASSES,
    STATUS_COLORS,
    LiveViewer,
    ObjectShape,
    RerunRecorder,
    TreeViewParams,
    compact_recording,
    git_revision,
    recording_id_for,
    sanitize_path,
)
from app.telemetry.signals import TerminationRequested, install_termination_handler, restore_handlers

__all__ = [
    "APPLICATION_ID",
    "LABEL_COLORS",
    "POINT_CLASSES",
    "STATUS_COLORS",
    "TASKS",
    "BlueprintParams",
    "LiveViewer",
    "ObjectShape",
    "RerunRecorder",
    "TerminationRequested",
    "TreeViewParams",
    "compact_recording",
    "default_blueprint",
    "git_revision",
    "task_blueprint",
    "view_names",
    "install_termination_handler",
    "read_chunks_by_entity",
    "read_entity_paths",
    "recording_id_for",
    "restore_handlers",
    "sanitize_path",
    "verify_recording",
]
