"""Errors the cell raises about its own data files and states."""

from __future__ import annotations


class ObjectDataError(ValueError):
    """An object data file that cannot be used; the message names the file, the entry and the field."""


class SceneError(RuntimeError):
    """A scene state that another cell cannot show: its bodies are not that cell's."""
