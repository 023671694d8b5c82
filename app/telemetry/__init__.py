"""Rerun telemetry: the recorder (behaviours.ports.Recorder), default blueprint, readback helpers."""

from app.telemetry.blueprint import default_blueprint
from app.telemetry.readback import read_chunks_by_entity, read_entity_paths, verify_recording
from app.telemetry.recorder import (
    APPLICATION_ID,
    LABEL_COLORS,
    STATUS_COLORS,
    ObjectShape,
    RerunRecorder,
    recording_id_for,
    sanitize_path,
)
from app.telemetry.signals import TerminationRequested, install_termination_handler, restore_handlers

__all__ = [
    "APPLICATION_ID",
    "LABEL_COLORS",
    "STATUS_COLORS",
    "ObjectShape",
    "RerunRecorder",
    "TerminationRequested",
    "default_blueprint",
    "install_termination_handler",
    "read_chunks_by_entity",
    "read_entity_paths",
    "recording_id_for",
    "restore_handlers",
    "sanitize_path",
    "verify_recording",
]
