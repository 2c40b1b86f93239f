"""Errors that are the user's to fix: printed as one line, never as a traceback."""

from __future__ import annotations


class UserError(Exception):
    """Bad input, missing file, missing SDK ... ; ``str(e)`` is the one line shown."""
