"""Recorded data from elsewhere and their model validation."""

from __future__ import annotations

from server.schemas.base import Answer, Document
from server.schemas.runs import ValidationCurves


class RecordingPublic(Answer):
    id: int
    name: str
    format: str
    """csv or mf4."""
    profile: str | None
    profile_version_id: int
    n_samples: int
    validation: Document
    created_by: str
    created_at: str


class RecordingDetail(ValidationCurves, RecordingPublic):
    """A recording with its model validation's curves."""
