"""The command protocol cores: a CommandClient and a CommandServer talking over a MemoryLink
(every frame really encoded and decoded by pymavlink), with a MockClock and frame loss."""

from __future__ import annotations

import logging
import math
from collections import deque
from collections.abc import Callable

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from protocols.base import LocalProtocolError, Peer, RemoteProtocolError, mavlink
from protocols.command import (
    DEFAULT_TIMEOUT_S,
    AdaptiveTimeout,
    CommandClient,
    CommandOutcome,
    CommandRefusedError,
    CommandRequest,
    CommandServer,
    CommandTimeoutError,
    clean_statustext,
    mav_cmd_name,
    mav_result_name,
)
from protocols.testing import MemoryLink, MockClock

GCS = (255, 190)
VEHICLE = (1, 1)
ARM = mavlink.MAV_CMD_COMPONENT_ARM_DISARM
TAKEOFF = mavlink.MAV_CMD_NAV_TAKEOFF
REPOSITION = mavlink.MAV_CMD_DO_REPOSITION

Drop = Callable[[int], bool]  # frame ordinal in that direction -> drop it?


def keep_all(_n: int) -> bool:
    return False


class Rig:
    """A ground client and a vehicle server joined by a MemoryLink, stepped by a MockClock."""

    def __init__(
        self,
        handler: Callable[[CommandRequest], CommandOutcome],
        *,
        drop_up: Drop = keep_all,
        drop_down: Drop = keep_all,
        **client_kwargs: object,
    ) -> None:
        self.clock = MockClock()
        self.link = MemoryLink(a=GCS, b=VEHICLE)
        self.server = CommandServer(*VEHICLE, handler)
        self.client = CommandClient(*GCS, Peer(*VEHICLE), **client_kwargs)  # type: ignore[arg-type]
        self.drop_up, self.drop_down = drop_up, drop_down
        self.n_up = self.n_down = 0
        self.at_vehicle: list[mavlink.MAVLink_message] = []  # everything the vehicle decoded
        self.at_ground: list[mavlink.MAVLink_message] = []

    @property
    def now(self) -> float:
        return self.clock.now

    def send(self, msgs: list[mavlink.MAVLink_message]) -> None:
        self.link.send_from_a(msgs)

    def _filter(self, queue: deque[bytes], drop: Drop, counter: str) -> None:
        frames = list(queue)
        queue.clear()
        for frame in frames:
            n = getattr(self, counter)
            setattr(self, counter, n + 1)
            if not drop(n):
                queue.append(frame)

    def pump(self) -> None:
        """Deliver what is in flight both ways, with the answers it provokes."""
        for _ in range(4):
            self._filter(self.link.pending_to_b, self.drop_up, "n_up")
            for msg in self.link.receive_at_b():
                self.at_vehicle.append(msg)
                self.link.send_from_b(self.server.receive(msg, self.now))
            self._filter(self.link.pending_to_a, self.drop_down, "n_down")
            for msg in self.link.receive_at_a():
                self.at_ground.append(msg)
                self.send(self.client.receive(msg, self.now))

    def run(self, dt: float = 1 / 32, limit: float = 60.0) -> None:
        """Step time until nothing is in flight (dt binary-exact, so deadlines land on steps)."""
        self.pump()
        while self.client.pending and self.now < limit:
            self.clock.advance(dt)
            self.send(self.client.tick(self.now))
            self.link.send_from_b(self.server.tick(self.now))
            self.pump()

    def command(self, command: int, params: list[float] | None = None, **kw: object):
        self.send(self.client.start(command, params or [], self.now, **kw))  # type: ignore[arg-type]
        self.run()
        results = self.client.take_events()
        assert len(results) == 1
        return results[0]

    def sent(self, kind: str) -> list[mavlink.MAVLink_message]:
        return [m for m in self.at_vehicle if m.get_type() == kind]

    def received(self, kind: str) -> list[mavlink.MAVLink_message]:
        return [m for m in self.at_ground if m.get_type() == kind]


class Recorder:
    """A vehicle handler answering from a table, recording every call."""

    def __init__(self, outcomes: dict[int, CommandOutcome] | None = None) -> None:
        self.outcomes = outcomes or {}
        self.calls: list[CommandRequest] = []

    def __call__(self, request: CommandRequest) -> CommandOutcome:
        self.calls.append(request)
        return self.outcomes.get(request.command, CommandOutcome.unsupported())


# --- results and reasons -------------------------------------------------------------------


def test_accepted_command() -> None:
    handler = Recorder({ARM: CommandOutcome.accepted()})
    rig = Rig(handler)
    result = rig.command(ARM, [1.0])
    assert result.ok and result.error is None and result.reason is None
    assert result.result == mavlink.MAV_RESULT_ACCEPTED
    assert result.result_name == "MAV_RESULT_ACCEPTED"
    assert result.command_name == "MAV_CMD_COMPONENT_ARM_DISARM"
    assert result.attempts == 1
    assert [c.param(1) for c in handler.calls] == [1.0]
    assert rig.received("STATUSTEXT") == []  # no reason, no text


def test_denied_with_reason_reaches_the_client_error() -> None:
    rig = Rig(Recorder({ARM: CommandOutcome.denied("PreArm: battery low")}))
    result = rig.command(ARM, [1.0])
    assert not result.ok
    assert result.result == mavlink.MAV_RESULT_DENIED
    assert result.statustext == "PreArm: battery low"
    assert result.error == "MAV_CMD_COMPONENT_ARM_DISARM denied: PreArm: battery low"
    assert isinstance(result.reason, CommandRefusedError)
    assert isinstance(result.reason, RemoteProtocolError)
    (text,) = rig.received("STATUSTEXT")
    assert text.severity == mavlink.MAV_SEVERITY_WARNING
    # The text goes before the ACK, so the client holds it when the result lands.
    kinds = [m.get_type() for m in rig.at_ground]
    assert kinds == ["STATUSTEXT", "COMMAND_ACK"]


def test_unknown_command_unsupported() -> None:
    rig = Rig(Recorder())
    result = rig.command(31999, [1, 2, 3])
    assert result.result == mavlink.MAV_RESULT_UNSUPPORTED
    assert result.error == "MAV_CMD_31999 unsupported"


@pytest.mark.parametrize(
    ("outcome", "word", "severity"),
    [
        (CommandOutcome.failed("Compass not calibrated"), "failed", mavlink.MAV_SEVERITY_WARNING),
        (CommandOutcome.temporarily_rejected("Busy"), "temporarily rejected", 4),
        (CommandOutcome.unsupported("No such thing"), "unsupported", 4),
    ],
)
def test_refusals_name_command_and_result(
    outcome: CommandOutcome, word: str, severity: int
) -> None:
    rig = Rig(Recorder({TAKEOFF: outcome}))
    result = rig.command(TAKEOFF, [0, 0, 0, 0, 0, 0, 10])
    assert result.error == f"MAV_CMD_NAV_TAKEOFF {word}: {outcome.reason}"
    assert rig.received("STATUSTEXT")[0].severity == severity


def test_accepted_with_remark_is_info() -> None:
    rig = Rig(Recorder({ARM: CommandOutcome.accepted("Arming motors")}))
    result = rig.command(ARM, [1])
    assert result.ok and result.statustext == "Arming motors"
    assert rig.received("STATUSTEXT")[0].severity == mavlink.MAV_SEVERITY_INFO


def test_warning_text_preferred_over_later_info() -> None:
    rig = Rig(Recorder({ARM: CommandOutcome.denied("PreArm: GPS fix")}))
    rig.send(rig.client.start(ARM, [1], rig.now))
    info = mavlink.MAVLink_statustext_message(mavlink.MAV_SEVERITY_INFO, b"EKF3 IMU0 in-flight")
    # An unrelated INFO line lands between the warning and the ACK.
    rig._filter(rig.link.pending_to_b, keep_all, "n_up")
    for msg in rig.link.receive_at_b():
        out = rig.server.receive(msg, rig.now)
        rig.link.send_from_b([out[0], info, out[1]])
    rig.pump()
    (result,) = rig.client.take_events()
    assert result.statustext == "PreArm: GPS fix"


# --- addressing ----------------------------------------------------------------------------


def test_ack_addressed_to_requester() -> None:
    rig = Rig(Recorder({ARM: CommandOutcome.accepted()}))
    rig.command(ARM, [1])
    (ack,) = rig.received("COMMAND_ACK")
    assert (ack.target_system, ack.target_component) == GCS
    assert (ack.get_srcSystem(), ack.get_srcComponent()) == VEHICLE


def test_two_ground_stations_each_get_their_own_ack() -> None:
    server = CommandServer(1, 1, Recorder({ARM: CommandOutcome.accepted()}))
    for sysid, compid in [(255, 190), (254, 1)]:
        link = MemoryLink(a=(sysid, compid), b=VEHICLE)
        link.send_from_a([mavlink.MAVLink_command_long_message(1, 1, ARM, 0, 1, 0, 0, 0, 0, 0, 0)])
        (msg,) = link.receive_at_b()
        (ack,) = server.receive(msg, 0.0)
        assert (ack.target_system, ack.target_component) == (sysid, compid)


def test_commands_for_others_are_ignored_broadcast_accepted() -> None:
    handler = Recorder({ARM: CommandOutcome.accepted()})
    server = CommandServer(1, 1, handler)
    link = MemoryLink(a=GCS, b=VEHICLE)
    cases = [((2, 1), False), ((1, 2), False), ((0, 0), True), ((1, 0), True), ((0, 1), True)]
    for (tsys, tcomp), answered in cases:
        link.send_from_a(
            [mavlink.MAVLink_command_long_message(tsys, tcomp, ARM, 0, 1, 0, 0, 0, 0, 0, 0)]
        )
        (msg,) = link.receive_at_b()
        assert bool(server.receive(msg, 0.0)) is answered
    assert len(handler.calls) == 3


def test_client_ignores_acks_not_addressed_to_it_or_from_elsewhere() -> None:
    client = CommandClient(*GCS, Peer(*VEHICLE))
    client.start(ARM, [1], 0.0)
    wrong = [
        (VEHICLE, (7, 190)),  # for another ground station
        (VEHICLE, (255, 7)),
        ((2, 1), GCS),  # from another vehicle
    ]
    for src, (tsys, tcomp) in wrong:
        link = MemoryLink(a=src, b=GCS)
        link.send_from_a(
            [
                mavlink.MAVLink_command_ack_message(
                    ARM, 0, 0, 0, target_system=tsys, target_component=tcomp
                )
            ]
        )
        (msg,) = link.receive_at_b()
        client.receive(msg, 0.1)
    assert client.in_flight(ARM) and client.ignored_acks == 3
    link = MemoryLink(a=VEHICLE, b=GCS)
    link.send_from_a([mavlink.MAVLink_command_ack_message(ARM, 0, 0, 0, 255, 190)])
    client.receive(link.receive_at_b()[0], 0.2)
    assert not client.in_flight(ARM) and client.result(ARM).ok


# --- retries and idempotency ---------------------------------------------------------------


def test_retries_increment_confirmation() -> None:
    handler = Recorder({ARM: CommandOutcome.accepted()})
    rig = Rig(handler, drop_up=lambda n: n < 2)
    result = rig.command(ARM, [1])
    assert result.ok and result.attempts == 3
    assert [m.confirmation for m in rig.sent("COMMAND_LONG")] == [2]
    assert [c.confirmation for c in handler.calls] == [2]
    # The resends went out one timeout apart.
    assert result.elapsed == pytest.approx(2 * DEFAULT_TIMEOUT_S, abs=1e-9)


def test_lost_ack_resend_is_answered_from_cache() -> None:
    handler = Recorder({TAKEOFF: CommandOutcome.accepted()})
    rig = Rig(handler, drop_down=lambda n: n == 0)  # the first ACK is lost
    result = rig.command(TAKEOFF, [0, 0, 0, 0, 0, 0, 10])
    assert result.ok and result.attempts == 2
    assert [m.confirmation for m in rig.sent("COMMAND_LONG")] == [0, 1]
    assert len(handler.calls) == 1  # one takeoff, not two
    assert rig.server.repeats == 1


def test_cached_refusal_resends_its_reason_too() -> None:
    handler = Recorder({ARM: CommandOutcome.denied("PreArm: battery low")})
    rig = Rig(handler, drop_down=lambda n: n < 2)  # the text and the ACK both lost once
    result = rig.command(ARM, [1])
    assert result.error == "MAV_CMD_COMPONENT_ARM_DISARM denied: PreArm: battery low"
    assert len(handler.calls) == 1


def test_confirmation_zero_after_completion_runs_anew() -> None:
    handler = Recorder({ARM: CommandOutcome.accepted()})
    rig = Rig(handler)
    assert rig.command(ARM, [1]).ok
    assert rig.command(ARM, [1]).ok  # within the window, but a new command (confirmation 0)
    assert len(handler.calls) == 2


def test_repeat_with_different_params_runs_anew() -> None:
    handler = Recorder({ARM: CommandOutcome.accepted()})
    server = CommandServer(1, 1, handler)
    link = MemoryLink(a=GCS, b=VEHICLE)

    def send(p1: float, confirmation: int, now: float) -> None:
        link.send_from_a(
            [mavlink.MAVLink_command_long_message(1, 1, ARM, confirmation, p1, 0, 0, 0, 0, 0, 0)]
        )
        for msg in link.receive_at_b():
            assert server.receive(msg, now)[-1].get_type() == "COMMAND_ACK"

    send(1.0, 0, 0.0)
    send(1.0, 1, 0.5)  # a resend: cached
    send(0.0, 1, 1.0)  # disarm now: different params, runs
    send(0.0, 2, 3.9)  # resend of that within 3 s of the last answer: cached
    send(0.0, 3, 7.5)  # after the window: runs again
    assert [c.param(1) for c in handler.calls] == [1.0, 0.0, 0.0]
    assert server.repeats == 2


def test_nan_params_match_as_repeats() -> None:
    handler = Recorder({REPOSITION: CommandOutcome.accepted()})
    server = CommandServer(1, 1, handler)
    link = MemoryLink(a=GCS, b=VEHICLE)
    nan = math.nan
    for confirmation in (0, 1, 2):
        link.send_from_a(
            [
                mavlink.MAVLink_command_long_message(
                    1, 1, REPOSITION, confirmation, -1, 0, 0, nan, 47.0, 8.0, nan
                )
            ]
        )
        server.receive(link.receive_at_b()[0], 0.1 * confirmation)
    assert len(handler.calls) == 1


def test_first_frames_lost_still_succeeds_within_retries() -> None:
    handler = Recorder({ARM: CommandOutcome.accepted()})
    rig = Rig(handler, drop_up=lambda n: n < 3)  # 3 of the 4 attempts lost
    result = rig.command(ARM, [1])
    assert result.ok and result.attempts == 4
    assert [c.confirmation for c in handler.calls] == [3]


def test_total_loss_fails_with_timeout_reason() -> None:
    rig = Rig(Recorder({ARM: CommandOutcome.accepted()}), drop_up=lambda n: True)
    result = rig.command(ARM, [1])
    assert not result.ok and result.result is None and result.result_name == "TIMEOUT"
    assert isinstance(result.reason, CommandTimeoutError)
    assert result.attempts == 4
    assert result.elapsed == pytest.approx(4 * DEFAULT_TIMEOUT_S, abs=1e-9)
    assert (
        result.error == "MAV_CMD_COMPONENT_ARM_DISARM: no COMMAND_ACK after 4 attempts over 6.0 s"
    )


def test_lost_answers_also_time_out_and_run_handler_once() -> None:
    handler = Recorder({ARM: CommandOutcome.accepted()})
    rig = Rig(handler, drop_down=lambda n: True)
    result = rig.command(ARM, [1])
    assert result.result is None and len(handler.calls) == 1
    assert rig.server.repeats == 3


# --- long-running commands -----------------------------------------------------------------


def test_in_progress_then_complete() -> None:
    handler = Recorder({TAKEOFF: CommandOutcome.in_progress(0)})
    rig = Rig(handler)
    rig.send(rig.client.start(TAKEOFF, [0, 0, 0, 0, 0, 0, 10], rig.now))
    rig.pump()
    assert rig.client.in_flight(TAKEOFF) and rig.client.progress(TAKEOFF) == 0
    (request,) = rig.server.running
    # Well past the ACK timeout: IN_PROGRESS stops the resends.
    for _ in range(100):
        rig.clock.advance(0.05)
        rig.send(rig.client.tick(rig.now))
        rig.pump()
    assert len(rig.sent("COMMAND_LONG")) == 1
    rig.link.send_from_b(rig.server.progress(request, 60, now=rig.now))
    rig.pump()
    assert rig.client.progress(TAKEOFF) == 60
    rig.clock.advance(8.0)  # under 10 s since the last progress
    rig.send(rig.client.tick(rig.now))
    rig.link.send_from_b(rig.server.complete(request, mavlink.MAV_RESULT_ACCEPTED, now=rig.now))
    rig.pump()
    (result,) = rig.client.take_events()
    assert result.ok and result.progress == 60 and len(handler.calls) == 1
    assert rig.server.running == []
    # The final ACK is cached too: a resend after completion gets it, not a second takeoff.
    link = MemoryLink(a=GCS, b=VEHICLE)
    link.send_from_a([mavlink.MAVLink_command_long_message(1, 1, TAKEOFF, 1, 0, 0, 0, 0, 0, 0, 10)])
    (ack,) = rig.server.receive(link.receive_at_b()[0], rig.now + 1.0)
    assert ack.result == mavlink.MAV_RESULT_ACCEPTED and len(handler.calls) == 1


def test_in_progress_resend_gets_latest_progress_without_rerun() -> None:
    handler = Recorder({TAKEOFF: CommandOutcome.in_progress(10)})
    server = CommandServer(1, 1, handler)
    link = MemoryLink(a=GCS, b=VEHICLE)
    link.send_from_a([mavlink.MAVLink_command_long_message(1, 1, TAKEOFF, 0, 0, 0, 0, 0, 0, 0, 10)])
    server.receive(link.receive_at_b()[0], 0.0)
    server.progress(server.running[0], 40, now=1.0)
    link.send_from_a([mavlink.MAVLink_command_long_message(1, 1, TAKEOFF, 1, 0, 0, 0, 0, 0, 0, 10)])
    (ack,) = server.receive(link.receive_at_b()[0], 30.0)  # running: never expires
    assert (ack.result, ack.progress) == (mavlink.MAV_RESULT_IN_PROGRESS, 40)
    assert len(handler.calls) == 1


def test_in_progress_then_silence_times_out() -> None:
    rig = Rig(Recorder({TAKEOFF: CommandOutcome.in_progress(30)}))
    result = rig.command(TAKEOFF, [0, 0, 0, 0, 0, 0, 10])
    assert result.result is None and result.progress == 30
    assert "in progress (30 %) but no final COMMAND_ACK within 10 s" in (result.error or "")
    assert result.elapsed == pytest.approx(10.0, abs=1e-9)


def test_complete_misuse_is_local_error() -> None:
    server = CommandServer(1, 1, Recorder({TAKEOFF: CommandOutcome.in_progress()}))
    link = MemoryLink(a=GCS, b=VEHICLE)
    link.send_from_a([mavlink.MAVLink_command_long_message(1, 1, TAKEOFF, 0, 0, 0, 0, 0, 0, 0, 10)])
    server.receive(link.receive_at_b()[0], 0.0)
    (request,) = server.running
    with pytest.raises(LocalProtocolError):
        server.complete(request, mavlink.MAV_RESULT_IN_PROGRESS, now=1.0)
    server.complete(request, mavlink.MAV_RESULT_FAILED, "Motor fault", now=1.0)
    with pytest.raises(LocalProtocolError):
        server.complete(request, mavlink.MAV_RESULT_ACCEPTED, now=2.0)
    with pytest.raises(LocalProtocolError):
        server.progress(request, 50, now=2.0)


# --- COMMAND_INT ---------------------------------------------------------------------------


def test_command_int_with_lat_lon() -> None:
    handler = Recorder({REPOSITION: CommandOutcome.accepted()})
    rig = Rig(handler)
    lat, lon = 47.3977419, 8.5455938
    result = rig.command(
        REPOSITION,
        [-1, 1, 0, math.nan, lat, lon, 30.0],
        use_int=True,
        frame=mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
    )
    assert result.ok
    (msg,) = rig.sent("COMMAND_INT")
    assert (msg.x, msg.y) == (473977419, 85455938)
    (req,) = handler.calls
    assert req.is_int and req.frame == mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT
    assert (req.x, req.y) == (473977419, 85455938)
    assert req.params[4:6] == (473977419.0, 85455938.0) and req.param(7) == 30.0
    assert math.isnan(req.param(4)) and req.confirmation == 0
    assert req.position() == pytest.approx((lat, lon), abs=1e-7)


def test_command_int_explicit_xy_and_local_frame() -> None:
    handler = Recorder({REPOSITION: CommandOutcome.accepted()})
    rig = Rig(handler)
    rig.command(REPOSITION, [0, 0, 0, 0, 0, 0, -2], use_int=True, x=1, y=-2)
    rig.command(
        REPOSITION, [0, 0, 0, 0, 1.5, -2.25, -2], use_int=True, frame=mavlink.MAV_FRAME_LOCAL_NED
    )
    assert [(c.x, c.y) for c in handler.calls] == [(1, -2), (15000, -22500)]
    assert handler.calls[1].position() == (1.5, -2.25)


def test_command_int_resend_after_completion_runs_again() -> None:
    # No confirmation field: only a resend of a still-running COMMAND_INT is deduplicated.
    handler = Recorder({REPOSITION: CommandOutcome.accepted()})
    rig = Rig(handler, drop_down=lambda n: n == 0)
    result = rig.command(REPOSITION, [0, 0, 0, 0, 47.0, 8.0, 10], use_int=True)
    assert result.ok and result.attempts == 2 and len(handler.calls) == 2


def test_command_int_refuses_nan_position() -> None:
    client = CommandClient(*GCS, Peer(*VEHICLE))
    with pytest.raises(LocalProtocolError, match="COMMAND_LONG"):
        client.start(REPOSITION, [0, 0, 0, 0, math.nan, 8.0, 10], 0.0, use_int=True)
    assert not client.pending  # nothing half-registered


# --- concurrency, timing and misuse --------------------------------------------------------


def test_one_in_flight_per_command_id_others_concurrent() -> None:
    handler = Recorder({ARM: CommandOutcome.accepted(), TAKEOFF: CommandOutcome.accepted()})
    rig = Rig(handler)
    rig.send(rig.client.start(ARM, [1], rig.now))
    with pytest.raises(LocalProtocolError, match="already in flight"):
        rig.client.start(ARM, [1], rig.now)
    rig.send(rig.client.start(TAKEOFF, [0, 0, 0, 0, 0, 0, 5], rig.now))
    assert sorted(rig.client.pending) == sorted([ARM, TAKEOFF])
    rig.run()
    results = rig.client.take_events()
    assert {r.command for r in results} == {ARM, TAKEOFF} and all(r.ok for r in results)
    rig.send(rig.client.start(ARM, [0], rig.now))  # free again once done


def test_bad_params_are_local_errors() -> None:
    client = CommandClient(*GCS, Peer(*VEHICLE))
    with pytest.raises(LocalProtocolError):
        client.start(ARM, [0] * 8, 0.0)
    with pytest.raises(LocalProtocolError):
        client.start(ARM, [1e39], 0.0)
    with pytest.raises(LocalProtocolError):
        client.start(70000, [], 0.0)
    with pytest.raises(LocalProtocolError):
        CommandClient(*GCS, Peer(0, 0))


def test_set_round_trip_adapts_timeout() -> None:
    t = AdaptiveTimeout()
    assert t.value == DEFAULT_TIMEOUT_S
    assert t.observe(0.001) == pytest.approx(0.25)  # the floor
    slow = AdaptiveTimeout()
    assert slow.observe(0.4) == pytest.approx(0.4 + 4 * 0.2 + 0.1)
    assert AdaptiveTimeout().observe(5.0) == 3.0  # the ceiling
    with pytest.raises(LocalProtocolError):
        t.observe(math.nan)

    rig = Rig(Recorder({ARM: CommandOutcome.accepted()}), drop_up=lambda n: n == 0)
    assert rig.client.set_round_trip(0.002) == pytest.approx(0.25)
    result = rig.command(ARM, [1])
    assert result.ok and result.attempts == 2
    assert result.elapsed == pytest.approx(0.25, abs=1e-9)
    assert rig.client.next_deadline() is None


def test_configurable_timeout_and_retries() -> None:
    rig = Rig(Recorder(), drop_up=lambda n: True, timeout=0.5, retries=1)
    result = rig.command(ARM, [1])
    assert result.attempts == 2 and result.elapsed == pytest.approx(1.0, abs=1e-9)


def test_late_duplicate_ack_is_ignored() -> None:
    rig = Rig(Recorder({ARM: CommandOutcome.accepted()}))
    rig.command(ARM, [1])
    link = MemoryLink(a=VEHICLE, b=GCS)
    link.send_from_a([mavlink.MAVLink_command_ack_message(ARM, 2, 0, 0, 255, 190)])
    rig.client.receive(link.receive_at_b()[0], rig.now)
    assert rig.client.take_events() == [] and rig.client.result(ARM).ok


# --- robustness ----------------------------------------------------------------------------


def test_handler_that_raises_gives_failed_internal_error(caplog: pytest.LogCaptureFixture) -> None:
    def broken(request: CommandRequest) -> CommandOutcome:
        raise ZeroDivisionError("oops")

    rig = Rig(broken)
    with caplog.at_level(logging.ERROR, logger="protocols.command"):
        result = rig.command(ARM, [1])
    assert result.result == mavlink.MAV_RESULT_FAILED
    assert result.error == "MAV_CMD_COMPONENT_ARM_DISARM failed: internal error"
    assert rig.server.internal_errors == 1
    assert "ZeroDivisionError" in caplog.text


@pytest.mark.parametrize(
    "garbage",
    [
        None,
        0,
        "ok",
        CommandOutcome(99),
        CommandOutcome(0, progress=300),
        CommandOutcome(0, result_param2=2**40),
    ],
)
def test_malformed_outcome_gives_failed(garbage: object, caplog: pytest.LogCaptureFixture) -> None:
    rig = Rig(lambda request: garbage)  # type: ignore[arg-type, return-value]
    with caplog.at_level(logging.CRITICAL):
        result = rig.command(ARM, [1])
    assert result.result == mavlink.MAV_RESULT_FAILED and result.statustext == "internal error"


def test_statustext_truncated_cleanly() -> None:
    text = "PreArm: Battery 1 below minimum arming voltage, charge it before flight please"
    cleaned = clean_statustext(text)
    assert len(cleaned) <= 50 and cleaned.endswith("...")
    assert text.startswith(cleaned[:-3])
    assert not cleaned[:-3].endswith(" ")
    assert cleaned == "PreArm: Battery 1 below minimum arming voltage..."
    assert clean_statustext("Température 5 °C\ntrop basse") == "Temperature 5 ?C trop basse"
    assert clean_statustext("x" * 80) == "x" * 47 + "..."
    rig = Rig(Recorder({ARM: CommandOutcome.denied(text)}))
    result = rig.command(ARM, [1])
    assert result.statustext == cleaned


def test_names() -> None:
    assert mav_cmd_name(400) == "MAV_CMD_COMPONENT_ARM_DISARM"
    assert mav_result_name(2) == "MAV_RESULT_DENIED"
    assert mav_result_name(6) == "MAV_RESULT_CANCELLED"
    assert mav_result_name(200) == "MAV_RESULT_200"


float32s = st.floats(width=32, allow_nan=True, allow_infinity=True)


class ChaosHandler:
    """A handler whose behaviour the example draws: answers, raises, or returns junk."""

    def __init__(self, behaviour: int, result: int) -> None:
        self.behaviour, self.result = behaviour, result

    def __call__(self, request: CommandRequest) -> CommandOutcome:
        if self.behaviour == 0:
            raise RuntimeError("handler bug")
        if self.behaviour == 1:
            return "junk"  # type: ignore[return-value]
        if self.behaviour == 2:
            return CommandOutcome.in_progress(50, "working")
        return CommandOutcome(self.result, reason="x" * 70)


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    command=st.integers(0, 65535),
    params=st.lists(float32s, min_size=7, max_size=7),
    xy=st.tuples(st.integers(-(2**31), 2**31 - 1), st.integers(-(2**31), 2**31 - 1)),
    use_int=st.booleans(),
    frame=st.integers(0, 255),
    confirmation=st.integers(0, 255),
    target=st.sampled_from([(1, 1), (0, 0), (1, 0), (2, 1), (1, 250)]),
    sender=st.tuples(st.integers(1, 255), st.integers(0, 255)),
    behaviour=st.integers(0, 3),
    result=st.sampled_from([0, 1, 2, 3, 4, 6, 7, 8, 9]),
    repeats=st.integers(1, 3),
)
def test_server_never_raises_on_any_command(
    command: int,
    params: list[float],
    xy: tuple[int, int],
    use_int: bool,
    frame: int,
    confirmation: int,
    target: tuple[int, int],
    sender: tuple[int, int],
    behaviour: int,
    result: int,
    repeats: int,
) -> None:
    logging.getLogger("protocols.command").disabled = True
    try:
        server = CommandServer(1, 1, ChaosHandler(behaviour, result))
        link = MemoryLink(a=sender, b=VEHICLE)
        if use_int:
            msg = mavlink.MAVLink_command_int_message(
                *target, frame, command, 0, 0, *params[:4], xy[0], xy[1], params[6]
            )
        else:
            msg = mavlink.MAVLink_command_long_message(*target, command, confirmation, *params)
        for i in range(repeats):
            link.send_from_a([msg])
            (decoded,) = link.receive_at_b()
            out = server.receive(decoded, 0.5 * i)
            if target in ((2, 1), (1, 250)):
                assert out == []
                continue
            ack = out[-1]
            assert ack.get_type() == "COMMAND_ACK" and ack.command == command
            assert (ack.target_system, ack.target_component) == sender
            if behaviour < 2:
                assert ack.result == mavlink.MAV_RESULT_FAILED
            # Every answer encodes: nothing the server builds can fail to pack.
            MemoryLink(a=VEHICLE, b=sender).send_from_a(out)
            server.tick(0.5 * i + 0.1)
    finally:
        logging.getLogger("protocols.command").disabled = False


def test_update_of_running_command_and_completing_both() -> None:
    handler = Recorder({TAKEOFF: CommandOutcome.in_progress(0)})
    server = CommandServer(1, 1, handler)
    link = MemoryLink(a=GCS, b=VEHICLE)
    for alt in (10.0, 20.0):  # the second, confirmation 0 and new params, is an update
        link.send_from_a(
            [mavlink.MAVLink_command_long_message(1, 1, TAKEOFF, 0, 0, 0, 0, 0, 0, 0, alt)]
        )
        server.receive(link.receive_at_b()[0], 0.0)
    first, second = server.running
    assert (first.param(7), second.param(7), len(handler.calls)) == (10.0, 20.0, 2)
    (ack,) = server.complete(first, 6, now=1.0)  # MAV_RESULT_CANCELLED: superseded
    assert ack.result == 6
    server.complete(second, mavlink.MAV_RESULT_ACCEPTED, now=2.0)
    assert server.running == []
    # A resend of the update gets the update's final ACK.
    link.send_from_a(
        [mavlink.MAVLink_command_long_message(1, 1, TAKEOFF, 1, 0, 0, 0, 0, 0, 0, 20.0)]
    )
    (ack,) = server.receive(link.receive_at_b()[0], 3.0)
    assert ack.result == mavlink.MAV_RESULT_ACCEPTED and len(handler.calls) == 2
