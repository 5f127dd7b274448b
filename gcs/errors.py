"""The ground station's one error type: a message an operator can act on, in one line."""

from __future__ import annotations


class GcsError(Exception):
    """Something the ground station could not do; ``str()`` is the whole explanation."""
