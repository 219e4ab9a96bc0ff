"""The error of a study's options (not a scenario key): exit 2 with one line."""

from __future__ import annotations


class StudyError(Exception):
    """Bad study options or an output folder holding another study: exit 2 with one line."""
