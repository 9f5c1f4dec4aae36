"""The rig emulator against hardware-protocol.md, over its real pty and TCP links."""

import contextlib
import json
import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import serial
from hypothesis import given
from hypothesis import strategies as st

from bilo.backend import Backend, Breath, Mode
from bilo.cli import main
from bilo.errors import ConfigError, RunError
from bilo.hardware import cart, protocol
from bilo.hardware.emulator import GLITCH_KINDS, EmulatorSettings, FaultPlan, corrupt_line
from bilo.hardware.protocol import BoardMode, Garbled
from bilo.loop import optimize
from bilo.records import RecordWriter, read_records
from bilo.session import RunSpec, make_backend, make_optimizer, start_setting

BILO = str(Path(sys.executable).with_name("bilo"))


def is_(kind):
    return lambda line: isinstance(protocol.decode_board(line), kind)


def start_powered(h, p="0.3000"):
    """What the hardware backend does first: SET then MODE POWERED; returns the clock line."""
    h.send(f"SET {p}")
    h.send("MODE POWERED")
    return h.cart_line()


def drive(h, settings):
    """Answer each breath with the next setting, as the direct loop's ask/apply does."""
    lines = []
    for p in settings:
        lines.append(h.cart_line())
        h.send(f"SET {p:.4f}")
    return lines


def parse(lines, mass_kg):
    parser = cart.BreathParser(mass_kg)
    return [parser.feed(line) for line in lines]


def test_ping_pong_and_acks(rig, host):
    emu, _ = rig(speed=50)
    h = host(emu)
    h.send("PING 41")
    assert h.wait_board(is_(protocol.Pong)) == "PONG 41\n"
    h.send("SET 0.123456")
    assert h.wait_board(is_(protocol.AckSet)) == "ACK SET 0.1235\n"
    h.send("MODE UNPOWERED")
    assert h.wait_board(is_(protocol.AckMode)) == "ACK MODE UNPOWERED\n"
    hb = protocol.decode_board(h.wait_board(is_(protocol.Heartbeat)))
    assert (hb.mode, hb.p) == (BoardMode.UNPOWERED, 0.1235)
    assert emu.commands() == [
        protocol.Ping(41),
        protocol.SetOnset(0.123456),
        protocol.SetMode(BoardMode.UNPOWERED),
    ]


def test_board_boots_off_and_leaves_the_subject_alone_until_the_first_mode(rig, host):
    emu, backend = rig(speed=50)
    h = host(emu)
    hb = protocol.decode_board(h.wait_board(is_(protocol.Heartbeat)))
    assert (hb.mode, hb.p) == (BoardMode.OFF, 0.5)
    h.send("SET 0.2500")
    h.wait_board(is_(protocol.AckSet))
    assert backend.calls == []
    h.send("MODE POWERED")
    h.wait_board(is_(protocol.AckMode))
    h.cart_line()  # the clock line: the session has started
    assert backend.calls[0] == ("set_mode", Mode.POWERED, {"onset": 0.25})


@pytest.mark.parametrize("p", ["0.0499", "0.9501", "1.5", "-0.3"])
def test_set_outside_the_board_range_is_refused(rig, host, p):
    emu, _ = rig(speed=50)
    h = host(emu)
    h.send(f"SET {p}")
    assert h.wait_board(lambda line: not line.startswith(("HB", "EVT"))) == "ERR 2 out-of-range\n"
    hb = protocol.decode_board(h.wait_board(is_(protocol.Heartbeat)))
    assert hb.p == 0.5  # unchanged
    h.send("SET 0.9500")  # the range's edge is accepted
    assert h.wait_board(is_(protocol.AckSet)) == "ACK SET 0.9500\n"


def test_a_setting_the_subject_cannot_walk_is_refused_too(rig, host):
    emu, backend = rig(speed=50)
    h = host(emu)
    start_powered(h)
    h.send("SET 0.9000")  # within the board's range, outside the analytic landscape's
    assert h.wait_board(is_(protocol.BoardError)) == "ERR 2 out-of-range\n"
    assert ("apply", None, {"onset": 0.9}) in backend.calls
    assert emu.board_p == 0.3


def test_heartbeats_every_100_ms_of_wall_time_with_simulated_board_time(rig, host):
    emu, _ = rig(speed=50)
    h = host(emu)
    h.wait_board(is_(protocol.Heartbeat))
    beats = [(t, protocol.decode_board(line)) for t, line in h.board_lines(1.0)]
    beats = [(t, m) for t, m in beats if isinstance(m, protocol.Heartbeat)]
    assert 9 <= len(beats) <= 11
    gaps = np.diff([t for t, _ in beats])
    assert abs(float(np.mean(gaps)) - 0.1) < 0.01
    board_ms = np.diff([m.t_ms for _, m in beats])
    assert abs(float(np.mean(board_ms)) - 100 * 50) < 250  # 100 ms of wall at 50x


def test_watchdog_unpowers_the_board_after_2_s_without_host_lines(rig, host):
    emu, backend = rig(speed=50)
    h = host(emu)
    start_powered(h)
    h.wait_board(is_(protocol.AckMode))
    last_line = time.monotonic()
    lines = h.board_lines(2.4)
    modes = [
        (t - last_line, m.mode)
        for t, line in lines
        if isinstance(m := protocol.decode_board(line), protocol.Heartbeat)
    ]
    switched = [t for t, mode in modes if mode is BoardMode.UNPOWERED]
    assert all(mode is BoardMode.POWERED for t, mode in modes if t < 1.95)
    assert switched and 1.95 <= switched[0] <= 2.2
    assert ("set_mode", Mode.UNPOWERED, None) in backend.calls  # the subject follows
    assert emu.board_mode is BoardMode.UNPOWERED
    assert emu.summary()["faults"]["watchdog"] == 1


def test_breaths_arrive_at_speed_times_real_time_with_h_and_y_in_the_units_of_the_cart(rig, host):
    speed = 50
    emu, _ = rig(subject=1, seed=3, speed=speed)
    h = host(emu)
    clock = start_powered(h)
    t_clock = time.monotonic()
    arrivals, lines = [], []
    for _ in range(12):
        lines.append(h.cart_line())
        arrivals.append(time.monotonic() - t_clock)
        h.send("SET 0.3000")
    assert clock.startswith("0.0,")
    parsed = parse([clock, *lines], emu.mass_kg)
    assert isinstance(parsed[0], cart.Rejected)  # the clock line only starts the clock
    breaths = parsed[1:]
    truth = emu.breaths
    t = np.array([b.t_s for b in truth])
    assert [b.t_s for b in breaths] == list(t)  # exactly: printed with repr
    assert np.allclose(arrivals, t / speed, atol=0.03, rtol=0)
    assert breaths[0].h_s == truth[0].h_s == t[0]
    assert np.allclose([b.h_s for b in breaths], [b.h_s for b in truth], atol=1e-12, rtol=0)
    assert np.max(np.abs(np.array([b.y for b in breaths]) - [b.y for b in truth])) < 1e-9
    vo2, vco2 = (float(v) for v in lines[0].split(",")[1:])
    assert vco2 / vo2 == pytest.approx(0.85)


def test_the_same_subject_and_seed_breathe_as_through_the_direct_backend(rig, host):
    rng = np.random.default_rng(11)
    settings = rng.uniform(0.13, 0.58, size=60)  # more decimals than the wire: quantized
    emu, _ = rig(subject=4, seed=9, speed=1000)
    h = host(emu)
    clock = start_powered(h, f"{settings[0]:.4f}")
    lines = drive(h, settings[1:])
    received = parse([clock, *lines], emu.mass_kg)[1:]

    direct = make_backend(RunSpec(backend="analytic", subject=4, seed=9))
    direct.set_mode(Mode.POWERED, {"onset": protocol.quantize(settings[0])})
    expected = []
    for p in settings[1:]:
        expected.append(direct.next_breath())
        direct.apply({"onset": protocol.quantize(p)})
    assert [b.t_s for b in received] == [b.t_s for b in expected]
    assert max(abs(r.y - e.y) for r, e in zip(received, expected, strict=True)) < 1e-9
    assert emu.summary()["faults"]["gate_timeouts"] == 0


class MiniHost(Backend):
    """The least a hardware backend does: SET/MODE on the serial line, breaths from the cart."""

    def __init__(self, emu):
        self.emu = emu
        self.serial = serial.Serial(emu.device, 115200, timeout=0)
        self.stream = socket.create_connection(("127.0.0.1", emu.port), timeout=5).makefile("r")
        self.stream.readline()
        self.parser = cart.BreathParser(emu.mass_kg)
        self.rejected = []

    @property
    def subject(self):
        return self.emu.backend.subject

    def set_mode(self, mode, setting=None):
        self.serial.write(f"SET {setting['onset']:.4f}\nMODE POWERED\n".encode())
        return setting

    def apply(self, setting):
        self.serial.write(f"SET {setting['onset']:.4f}\n".encode())
        return setting

    def next_breath(self):
        while True:
            r = self.parser.feed(self.stream.readline())
            if isinstance(r, cart.CartBreath):
                return Breath(r.t_s, r.h_s, r.y)
            self.rejected.append(r.reason)


def test_a_whole_session_through_the_emulator_makes_the_direct_loops_decisions(rig, tmp_path):
    # Subject 2 with seed 5 has no breath a cart would call implausible (see the report).
    spec = RunSpec(backend="analytic", subject=2, seed=5, minutes=50)
    start = start_setting(spec)

    def session(backend, name):
        optimizer = make_optimizer(spec, start, make_backend(spec).subject.tau_s)
        with RecordWriter(tmp_path / name) as writer:
            optimize(optimizer, backend, 50 * 60.0, writer)
        return [(r["t_s"], r["p_i"], r["p_k"]) for r in read_records(tmp_path / name)]

    direct = session(make_backend(spec), "direct.jsonl")
    emu, _ = rig(subject=2, seed=5, speed=100_000, gait_events=False)
    host = MiniHost(emu)
    emulated = session(host, "emulated.jsonl")
    assert host.rejected == ["first breath: no previous timestamp for h"]
    assert len(emulated) == len(direct) > 900
    assert [r[1:] for r in emulated] == [r[1:] for r in direct]  # every p_i and p_k, exactly
    assert np.allclose([r[0] for r in emulated], [r[0] for r in direct], rtol=0, atol=1e-9)
    assert emu.summary()["faults"]["gate_timeouts"] == 0


def test_without_a_reply_the_subject_breathes_on_after_the_gate_timeout(rig, host):
    emu, _ = rig(speed=1000, gate_timeout_s=0.2)
    h = host(emu)
    start_powered(h)
    t0 = time.monotonic()
    h.cart_line()
    h.cart_line()  # no SET in between
    assert time.monotonic() - t0 >= 0.19
    assert emu.summary()["faults"]["gate_timeouts"] >= 1


def test_options_round_like_a_cart_and_convert_with_the_given_mass_and_rer(rig, host):
    emu, _ = rig(speed=1000, decimals=2, mass_kg=80.0, rer=0.9)
    h = host(emu)
    start_powered(h)
    line = drive(h, [0.3])[0]
    t, vo2, vco2 = line.rstrip("\n").split(",")
    assert all(len(v.split(".")[1]) == 2 for v in (t, vo2, vco2))
    y = emu.breaths[0].y
    assert cart.brockway_w(float(vo2), float(vco2)) / 80.0 == pytest.approx(y, abs=0.01)
    assert float(vco2) / float(vo2) == pytest.approx(0.9, abs=0.01)


def cart_session(rig, host, faults, fault_seed=0, minutes=2.0):
    """A whole session of `minutes`, every line the cart sent read until the stream ends."""
    emu, _ = rig(speed=1000, faults=faults, fault_seed=fault_seed, minutes=minutes, linger_s=0)
    h = host(emu)
    lines = [start_powered(h)]
    while True:
        try:
            lines.append(h.cart_line())
        except EOFError:
            break
        # A reply to every line (only replies to good breaths gate); the board may be gone.
        with contextlib.suppress(serial.SerialException):
            h.send("SET 0.3000")
    assert emu.wait(2.0)
    return emu, lines


def test_dropped_cart_lines_are_lost_and_seeded(rig, host):
    faults = FaultPlan(cart_drop=0.3)
    emu, lines = cart_session(rig, host, faults)
    fates = [b.fate for b in emu.breaths]
    dropped = fates.count("dropped")
    assert 0.15 * len(fates) < dropped < 0.45 * len(fates)
    sent = [b.t_s for b in emu.breaths if b.fate == "ok"]
    assert [b.t_s for b in parse(lines, emu.mass_kg)[1:]] == sent
    again, _ = cart_session(rig, host, faults)
    assert [b.fate for b in again.breaths] == fates
    other, _ = cart_session(rig, host, faults, fault_seed=1)
    assert [b.fate for b in other.breaths] != [b.fate for b in emu.breaths]


def test_corrupt_cart_lines_never_parse_as_breaths(rig, host):
    emu, lines = cart_session(rig, host, FaultPlan(cart_corrupt=0.4))
    parsed = parse(lines, emu.mass_kg)[1:]
    corrupted = sum(b.fate == "corrupted" for b in emu.breaths)
    assert corrupted >= 8
    assert sum(isinstance(r, cart.Rejected) for r in parsed) == corrupted
    accepted = [r.t_s for r in parsed if isinstance(r, cart.CartBreath)]
    assert accepted == [b.t_s for b in emu.breaths if b.fate == "ok"]


@pytest.mark.parametrize("separator", [",", " "])
def test_corrupt_line_never_parses(separator):
    rng = np.random.default_rng(5)
    lines = (
        ["1834.21,1012.5,861.0\n", "3.1622776601683795,1176.25,999.8125\n"]
        if separator == ","
        else ["SET 0.3500\n", "ACK SET 0.3500\n", "HB 1200 POWERED 0.3500\n", "PONG 12\n"]
    )
    for line in lines:
        for _ in range(200):
            bad = corrupt_line(line, rng, separator)
            assert bad.endswith("\n") and bad != line
            if separator == ",":
                assert isinstance(cart.BreathParser(70).feed(bad), cart.Rejected | type(None))
            else:
                assert isinstance(protocol.decode_board(bad), protocol.Garbled)
                assert isinstance(protocol.decode_host(bad), protocol.Garbled)


BOARD_MESSAGES = st.one_of(
    st.builds(protocol.AckSet, st.floats(0.05, 0.95)),
    st.builds(protocol.AckMode, st.sampled_from(BoardMode)),
    st.builds(protocol.Pong, st.integers(-(10**6), 10**6)),
    st.builds(
        protocol.GaitEvent,
        st.integers(0, 10**9),
        st.sampled_from(["L", "R"]),
        st.sampled_from(["HS", "TO"]),
    ),
    st.builds(
        protocol.Heartbeat, st.integers(0, 10**9), st.sampled_from(BoardMode), st.floats(0, 1)
    ),
)
HOST_COMMANDS = st.one_of(
    st.builds(protocol.SetOnset, st.floats(0.05, 0.95)),
    st.builds(protocol.SetMode, st.sampled_from(BoardMode)),
    st.builds(protocol.Ping, st.integers(0, 10**6)),
)


@given(message=BOARD_MESSAGES, seed=st.integers(0, 2**32))
def test_a_corrupted_board_line_never_parses(message, seed):
    bad = corrupt_line(protocol.encode(message), np.random.default_rng(seed), " ")
    assert isinstance(protocol.decode_board(bad), Garbled)


@given(command=HOST_COMMANDS, seed=st.integers(0, 2**32))
def test_a_corrupted_host_line_never_parses(command, seed):
    bad = corrupt_line(protocol.encode(command), np.random.default_rng(seed), " ")
    assert isinstance(protocol.decode_host(bad), Garbled)


@given(
    t=st.floats(0, 1e5),
    vo2=st.floats(50, 6000),
    rer=st.floats(0.5, 1.5),
    seed=st.integers(0, 2**32),
)
def test_a_corrupted_cart_line_is_never_a_breath(t, vo2, rer, seed):
    parser = cart.BreathParser(70)
    parser.feed(f"{max(t - 3, 0) - 1!r},1000.0,850.0\n")  # a previous breath: h is known
    bad = corrupt_line(f"{t!r},{vo2!r},{vo2 * rer!r}\n", np.random.default_rng(seed), ",")
    assert isinstance(parser.feed(bad), cart.Rejected)


REASONS = {
    "repeat": "repeated",
    "zero": "zero",
    "absurd": "absurd",
    "out-of-order": "out-of-order",
    "empty": "empty",
    "partial": "partial",
}


@pytest.mark.parametrize("kind", GLITCH_KINDS)
def test_each_cart_glitch_is_a_line_the_parser_rejects_and_leaves_the_breaths_alone(
    rig, host, kind
):
    emu, lines = cart_session(rig, host, FaultPlan(glitch_rate=1.0, glitch_kinds=(kind,)), 0, 0.5)
    glitches = [e.line + "\n" for e in emu.log if e.fate == f"glitch:{kind}"]
    assert len(glitches) == len(emu.breaths) == emu.summary()["faults"]["glitches"][kind]
    parser = cart.BreathParser(emu.mass_kg)
    accepted, reasons = [], []
    parser.feed(lines[0])  # the clock line
    for line in lines[1:]:
        r = parser.feed(line)
        if line in glitches and isinstance(r, cart.Rejected):
            reasons.append(r.reason)
        elif isinstance(r, cart.CartBreath):
            accepted.append(r.t_s)
    assert len(reasons) == len(glitches)
    assert all(REASONS[kind] in reason for reason in reasons), reasons
    assert accepted == [b.t_s for b in emu.breaths]


def test_glitches_are_drawn_at_their_rate_from_the_seed(rig, host):
    faults = FaultPlan(glitch_rate=0.5)
    emu, _ = cart_session(rig, host, faults)
    counts = emu.summary()["faults"]["glitches"]
    assert 10 <= sum(counts.values()) <= 30
    assert sum(1 for v in counts.values() if v) >= 4
    again, _ = cart_session(rig, host, faults)
    assert again.summary()["faults"]["glitches"] == counts


def test_a_stalled_stream_sends_nothing_for_its_duration(rig, host):
    speed = 200
    emu, _ = rig(speed=speed, faults=FaultPlan(stall_at_s=20.0, stall_for_s=40.0))
    h = host(emu)
    start_powered(h)
    received = []
    while not received or received[-1][1] < 80:
        line = h.cart_line()
        received.append((time.monotonic(), float(line.split(",")[0])))
        h.send("SET 0.3000")
    t = np.array([r[1] for r in received])
    assert not np.any((t >= 20) & (t < 60))
    gap = int(np.argmax(np.diff(t)))
    assert t[gap] < 20 and t[gap + 1] >= 60
    assert received[gap + 1][0] - received[gap][0] >= (t[gap + 1] - t[gap]) / speed - 0.02
    withheld = [b for b in emu.breaths if b.fate == "withheld"]
    assert withheld and all(20 <= b.t_s < 60 for b in withheld)
    assert emu.summary()["faults"]["cart_withheld"] == len(withheld)


def test_board_error_at_its_board_time(rig, host):
    emu, _ = rig(speed=50, faults=FaultPlan(board_error_at_s=15.0))
    h = host(emu)
    lines = [line for _, line in h.board_lines(0.6)]
    errors = [i for i, line in enumerate(lines) if line.startswith("ERR")]
    assert [lines[i] for i in errors] == ["ERR 3 pressure-low\n"]
    beats = [
        (i, m.t_ms)
        for i, line in enumerate(lines)
        if isinstance(m := protocol.decode_board(line), protocol.Heartbeat)
    ]
    before = max(t for i, t in beats if i < errors[0])
    after = min(t for i, t in beats if i > errors[0])
    assert before <= 15000 <= after


def test_a_silent_board_answers_nothing_then_comes_back(rig, host):
    speed = 50
    emu, _ = rig(speed=speed, faults=FaultPlan(board_silent_at_s=20.0, board_silent_for_s=40.0))
    h = host(emu)
    while emu.board_time_s() < 25:
        time.sleep(0.01)
    h.drain()  # what was sent before the silence
    h.send("PING 1")
    quiet = h.board_lines(0.5)  # board time 25-50 s: silent
    assert quiet == []
    while emu.board_time_s() < 62:
        time.sleep(0.01)
    h.send("PING 2")
    assert h.wait_board(is_(protocol.Pong)) == "PONG 2\n"
    assert protocol.Ping(1) not in emu.commands()
    assert emu.summary()["faults"]["host_lines_ignored"] == 1


def test_a_board_silent_for_over_2_s_comes_back_unpowered(rig, host):
    speed = 50
    emu, _ = rig(speed=speed, faults=FaultPlan(board_silent_at_s=15.0, board_silent_for_s=110.0))
    h = host(emu)
    start_powered(h)
    h.wait_board(is_(protocol.AckMode))
    while emu.board_time_s() < 125:
        h.send("SET 0.3000")  # the hung board hears none of them
        time.sleep(0.1)
    h.drain()
    hb = protocol.decode_board(h.wait_board(is_(protocol.Heartbeat)))
    assert hb.mode is BoardMode.UNPOWERED and hb.t_ms >= 125000
    assert emu.summary()["faults"]["watchdog"] == 1


def test_lost_acks_leave_the_board_applying_and_heartbeating(rig, host):
    emu, backend = rig(speed=50, faults=FaultPlan(acks_lost_at_s=0.0, acks_lost_for_s=40.0))
    h = host(emu)
    start_powered(h, "0.2500")
    h.send("PING 3")
    h.wait_board(is_(protocol.Pong))
    h.drain()
    hb = protocol.decode_board(h.wait_board(is_(protocol.Heartbeat)))
    assert (hb.mode, hb.p) == (BoardMode.POWERED, 0.25)  # applied, never acknowledged
    assert backend.calls[0] == ("set_mode", Mode.POWERED, {"onset": 0.25})
    assert emu.summary()["faults"]["acks_lost"] == 2
    while emu.board_time_s() < 41:
        time.sleep(0.01)
    h.send("SET 0.2600")
    assert h.wait_board(is_(protocol.AckSet)) == "ACK SET 0.2600\n"


def test_serial_drops_are_seeded_per_direction(rig, host):
    def pings(fault_seed):
        emu, _ = rig(speed=50, faults=FaultPlan(serial_drop=0.3), fault_seed=fault_seed)
        h = host(emu)
        for n in range(100):
            h.send(f"PING {n}")
        pongs = {
            m.n
            for _, line in h.board_lines(0.3)
            if isinstance(m := protocol.decode_board(line), protocol.Pong)
        }
        heard = {c.n for c in emu.commands()}
        return heard, pongs

    heard, pongs = pings(0)
    assert 55 <= len(heard) <= 85  # 70 expected
    assert pongs <= heard and 0.5 * len(heard) <= len(pongs) < len(heard)
    assert pings(0)[0] == heard
    assert pings(1)[0] != heard


def test_corrupt_serial_lines_are_garbled_both_ways(rig, host):
    emu, _ = rig(speed=50, faults=FaultPlan(serial_corrupt=0.5), gait_events=False)
    h = host(emu)
    for n in range(60):
        h.send(f"PING {n}")
    received = [line for _, line in h.board_lines(0.4)]
    garbled = [line for line in received if isinstance(protocol.decode_board(line), Garbled)]
    corrupted_out = {e.line + "\n" for e in emu.log if e.direction == "out" and e.fate != "ok"}
    assert garbled and set(garbled) <= corrupted_out
    heard = {c.n for c in emu.commands()}
    faults = emu.summary()["faults"]
    assert len(heard) == 60 - faults["serial_in_corrupted"]
    assert 15 <= faults["serial_in_corrupted"] <= 45


def test_fault_plan_and_settings_validate_their_fields():
    with pytest.raises(ConfigError, match="cart_drop"):
        FaultPlan(cart_drop=1.5)
    with pytest.raises(ConfigError, match="serial_drop \\+ serial_corrupt"):
        FaultPlan(serial_drop=0.6, serial_corrupt=0.6)
    with pytest.raises(ConfigError, match="glitch_kinds"):
        FaultPlan(glitch_kinds=("cough",))
    with pytest.raises(ConfigError, match="speed"):
        EmulatorSettings(speed=0)
    with pytest.raises(ConfigError, match="mass"):
        EmulatorSettings(mass_kg=5)


def test_output_nobody_reads_is_flushed_whole_lines_at_a_time(rig, host):
    emu, _ = rig(speed=1000)  # about 2000 gait events a second once walking
    h = host(emu)
    start_powered(h)
    time.sleep(1.0)  # not reading the board
    lines = [line for _, line in h.board_lines(0.1)]
    assert emu.counts["pty_flushes"] >= 1 and emu.counts["pty_lost"] == 0
    assert lines and all(not isinstance(protocol.decode_board(x), Garbled) for x in lines)


def test_the_cart_can_also_append_to_a_file(rig, host, tmp_path):
    path = tmp_path / "breaths.csv"
    emu, _ = rig(speed=1000, breaths_file=path, faults=FaultPlan(glitch_rate=0.5))
    h = host(emu)
    lines = [h.header, start_powered(h), *drive(h, [0.3] * 8)]
    emu.stop()
    assert path.read_text().splitlines(keepends=True)[: len(lines)] == lines
    with pytest.raises(RunError, match="breaths file"):
        rig(breaths_file=path)  # never appends to an old session's file


def test_a_busy_port_is_a_clear_failure(rig):
    emu, _ = rig(speed=50)
    with pytest.raises(RunError, match=f"127.0.0.1:{emu.port}"):
        rig(port=emu.port)


def test_stop_releases_the_pty_and_the_port(rig, host):
    emu, _ = rig(speed=50)
    h = host(emu)
    emu.stop()
    assert not emu.running and emu.wait(0)
    with pytest.raises(ConnectionRefusedError):
        socket.create_connection(("127.0.0.1", emu.port), timeout=1)
    assert h.sock.recv(100) == b""  # the cart's stream ended
    with pytest.raises(serial.SerialException):
        for _ in range(50):
            h.serial.read(100)
            time.sleep(0.01)


def test_minutes_end_the_stream_after_the_first_breath_past_them(rig, host):
    emu, _ = rig(speed=2000, minutes=1.0, linger_s=5.0)
    h = host(emu)
    start_powered(h)
    times = []
    while not times or times[-1] <= 60:
        times.append(float(h.cart_line().split(",")[0]))
        h.send("SET 0.3000")
    h.drain()
    h.send("MODE UNPOWERED")  # the host's safe end: acknowledged, then the emulator stops
    assert h.wait_board(is_(protocol.AckMode)) == "ACK MODE UNPOWERED\n"
    assert emu.wait(2.0)
    assert emu.summary()["stopped_by"] == "minutes"
    assert times[-2] <= 60 < times[-1]


def read_ready(proc):
    line = proc.stdout.readline()
    assert line, proc.stderr.read()
    return line


def test_command_prints_where_to_connect_and_ends_cleanly_on_sigterm():
    args = ["rig-emulator", "--backend", "analytic", "--subject", "2", "--speed", "50"]
    proc = subprocess.Popen(
        [BILO, *args, "--json", "--quiet", "--seed", "4"],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        ready = json.loads(read_ready(proc))
        assert set(ready) >= {"device", "breaths"}
        assert ready["breaths"].startswith("tcp://127.0.0.1:")
        assert os.path.exists(ready["device"])
        port = serial.Serial(ready["device"], 115200, timeout=1)
        port.write(b"PING 9\n")
        reply = b""
        while b"PONG" not in reply:
            reply += port.readline()
        host, _, tcp_port = ready["breaths"].removeprefix("tcp://").partition(":")
        stream = socket.create_connection((host, int(tcp_port)), timeout=5).makefile("r")
        assert stream.readline() == "t_s,vo2_ml_min,vco2_ml_min\n"
        port.write(b"SET 0.3000\nMODE POWERED\n")
        lines = [stream.readline()]
        for _ in range(5):
            lines.append(stream.readline())
            port.write(b"SET 0.3000\n")
        port.close()
        proc.send_signal(signal.SIGTERM)
        out, err = proc.communicate(timeout=5)
    finally:
        proc.kill()
    assert proc.returncode == 0, err
    assert out == ""  # nothing after the ready line
    assert "stopped by signal" in err and "1 PING" in err
    # The subject of `bilo run --backend analytic --subject 2 --seed 4`, breath for breath.
    direct = make_backend(RunSpec(backend="analytic", subject=2, seed=4))
    direct.set_mode(Mode.POWERED, {"onset": 0.3})
    received = parse(lines, ready["mass_kg"])[1:]
    expected = [direct.next_breath() for _ in received]
    assert [b.t_s for b in received] == [b.t_s for b in expected]
    assert max(abs(r.y - e.y) for r, e in zip(received, expected, strict=True)) < 1e-9


def test_command_ends_by_itself_after_its_minutes():
    args = ["rig-emulator", "--backend", "analytic", "--speed", "2000", "--minutes", "0.5"]
    proc = subprocess.Popen(
        [BILO, *args, "--json", "--quiet", "--linger", "0.2", "--cart-drop", "0.2"],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        ready = json.loads(read_ready(proc))
        host, _, tcp_port = ready["breaths"].removeprefix("tcp://").partition(":")
        stream = socket.create_connection((host, int(tcp_port)), timeout=5).makefile("r")
        stream.readline()
        port = serial.Serial(ready["device"], 115200, timeout=0)
        port.write(b"SET 0.3000\nMODE POWERED\n")
        lines = []
        while line := stream.readline():
            lines.append(line)
            with contextlib.suppress(serial.SerialException):
                port.write(b"SET 0.3000\n")
        _, err = proc.communicate(timeout=5)
    finally:
        proc.kill()
    assert proc.returncode == 0, err
    assert "stopped by minutes" in err and "cart_dropped" in err
    assert float(lines[-2].split(",")[0]) <= 30 < float(lines[-1].split(",")[0])


def test_a_cart_client_joining_mid_session_gets_the_header_then_the_next_breaths(rig, host):
    emu, _ = rig(speed=1000)
    h = host(emu)
    start_powered(h)
    drive(h, [0.3] * 3)
    late = socket.create_connection(("127.0.0.1", emu.port), timeout=5).makefile("r")
    assert late.readline() == "t_s,vo2_ml_min,vco2_ml_min\n"
    time.sleep(0.05)  # registered by now
    mine = drive(h, [0.3] * 3)
    theirs = [late.readline() for _ in range(3)]
    assert theirs == mine


def test_command_text_mode_and_sigint():
    proc = subprocess.Popen(
        [BILO, "rig-emulator", "--backend", "analytic", "--quiet"],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        first = read_ready(proc)
        second = proc.stdout.readline()
        assert "/dev/pts/" in first and "tcp://127.0.0.1:" in first
        assert "--backend hardware" in second and "--mass" in second
        proc.send_signal(signal.SIGINT)
        out, err = proc.communicate(timeout=5)
    finally:
        proc.kill()
    assert proc.returncode == 0, err
    assert out == ""


def test_command_rejects_bad_options_with_one_line(capsys):
    assert main(["rig-emulator", "--backend", "analytic", "--speed", "0"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "speed" in err
    assert main(["rig-emulator", "--backend", "analytic", "--cart-drop", "2"]) == 2
    assert "cart_drop" in capsys.readouterr().err
