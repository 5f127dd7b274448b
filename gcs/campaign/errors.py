"""The errors a campaign raises: a user's mistake (one line, exit 2) or our own failure."""

from __future__ import annotations

from gcs.errors import GcsError

__all__ = ["CampaignError", "CampaignUsageError"]


class CampaignError(GcsError):
    """The campaign itself could not run (its directory, its workers): exit 1."""


class CampaignUsageError(CampaignError):
    """A mistake in what was asked (a ``--vary`` spec, a plan, ``--resume`` against another
    campaign): the message is the one line to print; exit 2."""
