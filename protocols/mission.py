"""The MAVLink mission protocol (mavlink.io/en/services/mission.html), sans-IO: the public
surface, gathered from its three modules.

- ``protocols.mission_items``: one item type (``MissionItem``) and one validator
  (``validate_item``, ``item_problem``, ``fence_problem``) shared by both sides.
- ``protocols.mission_server``: ``MissionServer``, the vehicle side. It owns the stored
  mission, answers downloads, and drives uploads, staged and swapped in whole.
- ``protocols.mission_client``: ``MissionClient``, the ground side, one operation at a time
  (upload, download, clear, set current).

Both cores take decoded pymavlink messages and the caller's time (float seconds on any
monotonic clock) in ``receive(msg, now)`` and ``tick(now)`` and return the messages to send;
neither reads a clock, touches a socket or raises for what a peer sends. Each core's rules are
one ``protocols.state.TransitionTable``, described in ``docs/protocols.md``, "Mission
protocol".
"""

from __future__ import annotations

from protocols.mission_client import (
    MAX_REPEATED_REQUESTS,
    SPEC_ACK_TIMEOUT_S,
    SPEC_ITEM_TIMEOUT_S,
    SPEC_RETRIES,
    MissionClient,
    MissionTimeouts,
    Operation,
    TransferResult,
)
from protocols.mission_items import (
    ACCEPTED,
    ALL,
    CANCELLED,
    DEFAULT_COMMANDS,
    DEFAULT_FRAMES,
    DIALECT_COMMANDS,
    FENCE,
    FENCE_COMMANDS,
    MISSION,
    RALLY,
    RALLY_COMMANDS,
    InvalidItemError,
    ItemProblem,
    MissionItem,
    MissionRejectedError,
    MissionTimeoutError,
    MissionTransferError,
    command_name,
    fence_problem,
    item_problem,
    validate_item,
)
from protocols.mission_server import (
    ARDUPILOT_GIVE_UP_S,
    ARDUPILOT_REREQUEST_S,
    ClearRefused,
    CurrentChanged,
    MissionCleared,
    MissionEvent,
    MissionReplaced,
    MissionServer,
    UploadFailed,
)

__all__ = [
    "ACCEPTED",
    "ALL",
    "ARDUPILOT_GIVE_UP_S",
    "ARDUPILOT_REREQUEST_S",
    "CANCELLED",
    "DEFAULT_COMMANDS",
    "DEFAULT_FRAMES",
    "DIALECT_COMMANDS",
    "FENCE",
    "FENCE_COMMANDS",
    "MAX_REPEATED_REQUESTS",
    "MISSION",
    "RALLY",
    "RALLY_COMMANDS",
    "SPEC_ACK_TIMEOUT_S",
    "SPEC_ITEM_TIMEOUT_S",
    "SPEC_RETRIES",
    "ClearRefused",
    "CurrentChanged",
    "InvalidItemError",
    "ItemProblem",
    "MissionCleared",
    "MissionClient",
    "MissionEvent",
    "MissionItem",
    "MissionRejectedError",
    "MissionReplaced",
    "MissionServer",
    "MissionTimeoutError",
    "MissionTimeouts",
    "MissionTransferError",
    "Operation",
    "TransferResult",
    "UploadFailed",
    "command_name",
    "fence_problem",
    "item_problem",
    "validate_item",
]
