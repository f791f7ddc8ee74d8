"""User-facing errors: anything the user can fix, reported as one line with exit code 2."""

from __future__ import annotations

__all__ = ["UserError"]


class UserError(Exception):
    """A problem with the user's input; ``str(error)`` is one line naming what and where."""
