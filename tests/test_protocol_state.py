"""The one state-machine idiom of the protocol cores (``protocols.state``): the helper's rules,
and each core's table complete over what a peer can send."""

from __future__ import annotations

import enum
from collections.abc import Callable

import pytest

from protocols import command, mission_client, mission_server, params
from protocols.base import LocalProtocolError, Peer, mavlink
from protocols.mission import MissionClient, MissionItem, MissionServer
from protocols.state import Rule, TransitionTable
from protocols.testing import MemoryLink

GCS = (255, 190)
OTHER_GCS = (254, 190)
VEHICLE = (1, 1)
Msg = mavlink.MAVLink_message


class Light(enum.Enum):
    RED = "red"
    GREEN = "green"


class Go(enum.Enum):
    PRESS = "press"
    WAIT = "wait"


LIGHTS: TransitionTable[Light, Go, Light] = TransitionTable(
    "crossing", {Light.RED: {Go.PRESS: Light.GREEN}, Light.GREEN: {Go.WAIT: Light.RED}})


# -- the helper ------------------------------------------------------------------------------


def test_a_listed_pair_gives_its_row() -> None:
    assert LIGHTS.lookup(Light.RED, Go.PRESS) is Light.GREEN
    assert LIGHTS.listed(Light.GREEN, Go.WAIT) and not LIGHTS.listed(Light.GREEN, Go.PRESS)
    assert set(LIGHTS.pairs()) == {(Light.RED, Go.PRESS), (Light.GREEN, Go.WAIT)}


def test_an_unlisted_pair_is_a_local_protocol_error_naming_table_state_and_event() -> None:
    with pytest.raises(LocalProtocolError, match="crossing: no transition from GREEN on PRESS"):
        LIGHTS.lookup(Light.GREEN, Go.PRESS)
    with pytest.raises(LocalProtocolError):
        LIGHTS.lookup("AMBER", Go.WAIT)  # type: ignore[arg-type]  # not a state at all


def test_unlisted_names_the_gaps_of_a_table() -> None:
    assert LIGHTS.unlisted(list(Light), list(Go)) == [(Light.RED, Go.WAIT),
                                                      (Light.GREEN, Go.PRESS)]
    assert LIGHTS.unlisted([Light.RED], [Go.PRESS]) == []


def test_the_table_is_a_copy_of_the_rows_given() -> None:
    rows = {Light.RED: {Go.PRESS: Light.GREEN}}
    table: TransitionTable[Light, Go, Light] = TransitionTable("t", rows)
    rows[Light.RED][Go.WAIT] = Light.RED
    assert not table.listed(Light.RED, Go.WAIT)


def test_a_rule_holds_its_action_to_the_states_it_lists() -> None:
    rule: Rule[Light, str] = Rule.of("turn", Light.GREEN)
    table: TransitionTable[Light, Go, Rule[Light, str]] = TransitionTable(
        "rules", {Light.RED: {Go.PRESS: rule}})
    rule.check(table, Light.RED, Go.PRESS, Light.GREEN)  # listed: fine
    with pytest.raises(LocalProtocolError, match="rules: PRESS in RED led to RED"):
        rule.check(table, Light.RED, Go.PRESS, Light.RED)


# -- each core's table -----------------------------------------------------------------------


def test_command_client_lists_both_acks_in_every_state() -> None:
    table = command._TRANSITIONS
    assert table.unlisted(list(command._State), command._WIRE_EVENTS) == []
    # A stray ACK (nothing in flight) is an explicit no-op, not a gap.
    assert table.lookup(command._State.DONE, command._Event.ACK_FINAL) is command._State.DONE
    # Our own timers: no resend once the vehicle said IN_PROGRESS, nothing after DONE.
    with pytest.raises(LocalProtocolError):
        table.lookup(command._State.IN_PROGRESS, command._Event.TIMEOUT_RESEND)
    with pytest.raises(LocalProtocolError):
        table.lookup(command._State.DONE, command._Event.TIMEOUT_GIVE_UP)


def test_parameter_fetch_lists_every_value_in_every_running_phase() -> None:
    table = params._FETCH_TRANSITIONS
    running = [p for p in params._Phase if p is not params._Phase.DONE]
    assert table.unlisted(running, params._FETCH_WIRE_EVENTS) == []
    assert params._Phase.DONE not in table.states  # final: a fetch that ended takes nothing
    with pytest.raises(LocalProtocolError):
        table.lookup(params._Phase.STREAMING, params._FetchEvent.LIST_TIMEOUT_RESEND)


def test_mission_server_lists_every_event_a_peer_can_make() -> None:
    table = mission_server._SERVER_TABLE
    for state, events in mission_server._SERVER_WIRE_EVENTS.items():
        assert table.unlisted([state], events) == [], state
    up, ev = mission_server._Up, mission_server._UpEvent
    # The deliberate non-answers are rows of the table, and say what they do.
    assert table.lookup(up.RECEIVING, ev.ITEM_OLD).action is MissionServer._t_ignore
    assert table.lookup(up.RECEIVING, ev.ACK_OTHER).action is MissionServer._t_ignore
    assert table.lookup(up.IDLE, ev.ITEM_OTHER).action is MissionServer._t_repeat_ack
    with pytest.raises(LocalProtocolError):  # the upload timers run only during an upload
        table.lookup(up.IDLE, ev.REREQUEST)


def test_mission_client_lists_every_mission_message_in_every_state() -> None:
    table = mission_client._CLIENT_TABLE
    st = mission_client._St
    assert table.unlisted(list(st), mission_client._CLIENT_KINDS) == []
    waits = [st.UPLOAD, st.DOWNLOAD_COUNT, st.CLEAR, st.SET_CURRENT]
    assert table.unlisted(waits, [mission_client.TIMEOUT, mission_client.GIVE_UP]) == []
    for state in (st.IDLE, st.DOWNLOAD_ITEMS):  # no ack timer there
        with pytest.raises(LocalProtocolError):
            table.lookup(state, mission_client.TIMEOUT)
    rule = table.lookup(st.UPLOAD, "MISSION_CURRENT")
    assert rule.action is MissionClient._ignore and rule.to == {st.UPLOAD}


# -- the tables against real messages: nothing a peer sends finds a gap ------------------------


def _item(seq: int) -> MissionItem:
    return MissionItem(seq=seq, frame=mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
                       command=mavlink.MAV_CMD_NAV_WAYPOINT, x=473977419, y=85455938, z=10.0)


def _vehicle_says(target: tuple[int, int]) -> list[Msg]:
    """One of each mission message a vehicle sends a ground station."""
    t = Peer(*target)
    m = mavlink.MAV_MISSION_TYPE_MISSION
    return [
        mavlink.MAVLink_mission_request_int_message(*target, 0, m),
        mavlink.MAVLink_mission_request_message(*target, 1, m),
        mavlink.MAVLink_mission_ack_message(*target, mavlink.MAV_MISSION_INVALID_SEQUENCE, m),
        mavlink.MAVLink_mission_count_message(*target, 3, m),
        _item(0).to_message(t),
        _item(1).to_message(t, legacy=True),
        mavlink.MAVLink_mission_current_message(0, 2, 0, 0),
    ]


def _download_items(client: MissionClient, link: MemoryLink) -> None:
    client.start_download(0.0)
    link.send_from_b([mavlink.MAVLink_mission_count_message(*GCS, 5, 0)])
    client.receive(link.receive_at_a()[0], 0.1)


CLIENT_STARTS: dict[str, Callable[[MissionClient, MemoryLink], None]] = {
    "idle": lambda c, link: None,
    "upload": lambda c, link: link.send_from_a(c.start_upload([_item(0), _item(1)], 0.0)),
    "download count": lambda c, link: link.send_from_a(c.start_download(0.0)),
    "download items": _download_items,
    "clear": lambda c, link: link.send_from_a(c.start_clear(0.0)),
    "set current": lambda c, link: link.send_from_a(c.start_set_current(1, 0.0)),
}


@pytest.mark.parametrize("state", list(CLIENT_STARTS))
def test_every_vehicle_message_in_every_client_state_is_a_row(state: str) -> None:
    for index in range(len(_vehicle_says(GCS))):
        link = MemoryLink(a=GCS, b=VEHICLE)
        client = MissionClient(Peer(*VEHICLE), Peer(*GCS))
        CLIENT_STARTS[state](client, link)
        link.receive_at_b()
        link.send_from_b([_vehicle_says(GCS)[index]])
        (msg,) = link.receive_at_a()
        replies = client.receive(msg, 0.2)  # raises LocalProtocolError on a gap
        assert isinstance(replies, list)


def test_a_streamed_mission_current_during_an_upload_is_ignored_by_its_row() -> None:
    link = MemoryLink(a=GCS, b=VEHICLE)
    client = MissionClient(Peer(*VEHICLE), Peer(*GCS))
    client.start_upload([_item(0), _item(1)], 0.0)
    link.send_from_b([mavlink.MAVLink_mission_current_message(0, 2, 0, 0)])
    assert client.receive(link.receive_at_a()[0], 0.1) == []
    assert client.busy and client.result is None


def _ground_says(target: tuple[int, int]) -> list[Msg]:
    """One of each mission message a ground station sends a vehicle."""
    m = mavlink.MAV_MISSION_TYPE_MISSION
    t = Peer(*target)
    return [
        mavlink.MAVLink_mission_count_message(*target, 3, m),
        mavlink.MAVLink_mission_count_message(*target, 0, m),
        _item(0).to_message(t),
        _item(1).to_message(t),
        _item(2).to_message(t, legacy=True),
        mavlink.MAVLink_mission_ack_message(*target, mavlink.MAV_MISSION_ACCEPTED, m),
        mavlink.MAVLink_mission_clear_all_message(*target, m),
        mavlink.MAVLink_mission_request_list_message(*target, m),
        mavlink.MAVLink_mission_request_int_message(*target, 0, m),
        mavlink.MAVLink_mission_request_message(*target, 0, m),
        mavlink.MAVLink_mission_set_current_message(*target, 0),
    ]


@pytest.mark.parametrize("uploading", [False, True])
@pytest.mark.parametrize("sender", [GCS, OTHER_GCS])
def test_every_ground_message_in_every_server_state_is_a_row(
        uploading: bool, sender: tuple[int, int]) -> None:
    for index in range(len(_ground_says(VEHICLE))):
        server = MissionServer(*VEHICLE, items=[_item(0)])
        uploader = MemoryLink(a=GCS, b=VEHICLE)
        if uploading:
            uploader.send_from_a([mavlink.MAVLink_mission_count_message(*VEHICLE, 3, 0)])
            server.receive(uploader.receive_at_b()[0], 0.0)
            assert server.busy
        link = MemoryLink(a=sender, b=VEHICLE)
        link.send_from_a([_ground_says(VEHICLE)[index]])
        (msg,) = link.receive_at_b()
        assert isinstance(server.receive(msg, 0.1), list)  # raises on a gap


def test_a_duplicate_item_after_a_retry_is_ignored_by_its_row_and_the_upload_goes_on() -> None:
    link = MemoryLink(a=GCS, b=VEHICLE)
    server = MissionServer(*VEHICLE)
    link.send_from_a([mavlink.MAVLink_mission_count_message(*VEHICLE, 3, 0),
                      _item(0).to_message(Peer(*VEHICLE)), _item(0).to_message(Peer(*VEHICLE))])
    count, first, again = link.receive_at_b()
    server.receive(count, 0.0)
    assert [m.seq for m in server.receive(first, 0.1)] == [1]  # asks for the next
    assert server.receive(again, 0.2) == []  # the duplicate: ITEM_OLD, ignore
    assert server.busy and server.take_events() == []
