"""Errors the cell raises about its own data files."""

from __future__ import annotations


class ObjectDataError(ValueError):
    """An object data file that cannot be used; the message names the file, the entry and the field."""
