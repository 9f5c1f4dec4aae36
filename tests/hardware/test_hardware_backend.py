import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from rig_fakes import FakeRig

from bilo import records
from bilo.backend import Mode
from bilo.errors import RunError
from bilo.hardware import protocol as proto
from bilo.hardware.backend import HARD_LIMITS, HardwareBackend, RigSettings, clamp
from bilo.hardware.cart import BreathParser, brockway_w
from bilo.loop import optimize
from bilo.optimizers.koller import KollerOptimizer, KollerSettings

BREATHS = [(1.0 + 3.0 * k, 5.0 + 0.01 * k) for k in range(400)]


def _backend(rig, tmp_path=None, **settings):
    log = None if tmp_path is None else records.RecordWriter(tmp_path / "rig.jsonl")
    backend = HardwareBackend(
        rig.board,
        rig.cart,
        rig.mass_kg,
        settings=RigSettings(**settings),
        log=log,
        clock=rig.clock,
        waiter=rig.wait,
    )
    backend.connect()
    return backend


def _log(tmp_path):
    return list(records.read_records(tmp_path / "rig.jsonl"))


def test_breaths_come_with_cart_intervals_and_brockway_power(tmp_path):
    rig = FakeRig(breaths=BREATHS)
    backend = _backend(rig, tmp_path)
    backend.set_mode(Mode.POWERED, {"onset": 0.3})
    got = [backend.next_breath() for _ in range(5)]
    # The first cart breath only starts the clock.
    assert [b.t_s for b in got] == [t for t, _ in BREATHS[1:6]]
    assert all(b.h_s == pytest.approx(3.0) for b in got)
    np.testing.assert_allclose([b.y for b in got], [y for _, y in BREATHS[1:6]], rtol=1e-12)
    assert rig.commands("SET") == [(pytest.approx(0.0, abs=0.1), "SET 0.3000")]
    assert rig.mode is proto.BoardMode.POWERED
    backend.close()
    assert rig.sent[-1][1] == "MODE UNPOWERED\n"
    log = _log(tmp_path)
    assert {"board", "cart", "host"} == {r["link"] for r in log}
    assert any(r["dir"] == "rx" and r["line"].startswith("ACK SET") for r in log)


def test_settings_are_clamped_and_rounded_before_sending():
    rig = FakeRig(breaths=BREATHS)
    backend = _backend(rig)
    assert backend.apply({"onset": 0.9}) == {"onset": 0.58}
    assert backend.apply({"onset": 0.123456}) == {"onset": 0.13}
    assert backend.apply({"onset": 0.333333}) == {"onset": 0.3333}
    assert [c for _, c in rig.commands("SET")] == ["SET 0.5800", "SET 0.1300", "SET 0.3333"]


@given(st.floats(allow_nan=True, allow_infinity=True))
def test_clamp_always_within_the_hard_limits(p):
    sent = clamp(p, HARD_LIMITS)
    assert HARD_LIMITS[0] <= sent <= HARD_LIMITS[1]
    assert sent == round(sent, 4)


@given(
    lo=st.floats(0.05, 0.5),
    width=st.floats(0.01, 0.45),
    p=st.floats(-1e6, 1e6, allow_nan=False),
)
def test_clamp_holds_any_valid_limits(lo, width, p):
    hi = min(lo + width, 0.95)
    sent = clamp(p, (lo, hi))
    assert round(lo, 4) - 1e-12 <= sent <= round(hi, 4) + 1e-12


def test_glitchy_breaths_never_reach_the_optimizer(tmp_path):
    _, y = BREATHS[3]
    vo2 = 60 * y * 70 / (16.58 + 4.51 * 0.85)
    glitches = {
        3: [
            "\n",
            "12.0,500\n",
            f"{BREATHS[2][0]},{vo2},{0.85 * vo2}\n",
            "20.0,0,0\n",
            "21.0,90000,80000\n",
            "5.0,1000,850\n",
            "x,y,z\n",
            "22.0,1000,3000\n",
        ],
    }
    rig = FakeRig(breaths=BREATHS, extra_cart_lines=glitches)
    backend = _backend(rig, tmp_path)
    backend.set_mode(Mode.POWERED, {"onset": 0.3})
    got = [backend.next_breath() for _ in range(6)]
    assert [b.t_s for b in got] == [t for t, _ in BREATHS[1:7]]
    reasons = [r["rejected"] for r in _log(tmp_path) if "rejected" in r]
    for expected in (
        "empty line",
        "partial line",
        "zero or negative",
        "absurd VO2",
        "out-of-order",
        "not numbers",
        "absurd RER",
        "first breath",
    ):
        assert any(expected in reason for reason in reasons), expected


@given(st.lists(st.text(max_size=40), max_size=30))
def test_breath_parser_never_raises_and_accepts_only_plausible_breaths(lines):
    parser = BreathParser(70.0)
    last_t = -math.inf
    for line in ["t_s,vo2_ml_min,vco2_ml_min\n", *[s + "\n" for s in lines]]:
        outcome = parser.feed(line)
        if outcome is not None and hasattr(outcome, "y"):
            assert outcome.t_s > last_t and outcome.h_s >= parser.limits.h_min_s
            assert 0 < outcome.y < brockway_w(6000, 9000) / 70
            last_t = outcome.t_s


def _faulted_run(rig, tmp_path, breaths=60, **settings):
    backend = _backend(rig, tmp_path, **settings)
    backend.set_mode(Mode.POWERED, {"onset": 0.35})
    got = [backend.next_breath() for _ in range(breaths)]
    backend.close()
    return backend, got


def _assert_safe_and_resumed(rig, backend, got, tmp_path, fault_word):
    assert backend.faults and fault_word in backend.faults[0]
    t_fault = next(r["wall_s"] for r in _log(tmp_path) if r.get("event") == "fault")
    # MODE UNPOWERED was commanded at the fault, before any further SET or MODE POWERED.
    unpowered = [t for t, c in rig.sent if c == "MODE UNPOWERED\n" and t >= t_fault - 1e-3]
    assert unpowered and unpowered[0] - t_fault < 0.02
    powering = [
        t
        for t, c in rig.sent
        if (c.startswith("SET") or c == "MODE POWERED\n") and t_fault - 1e-3 <= t < unpowered[0]
    ]
    assert not powering
    # No breath that ended while faulted, nor the first one after re-powering, was delivered.
    resumed = [b for b in got if b.resumed]
    assert len(resumed) == 1
    t_resumed_event = next(r["wall_s"] for r in _log(tmp_path) if r.get("event") == "resumed")
    assert not any(t_fault <= b.t_s <= t_resumed_event + 3.0 for b in got if not b.resumed)
    paused = [r for r in _log(tmp_path) if str(r.get("rejected", "")).startswith("paused")]
    assert paused
    assert rig.mode is proto.BoardMode.UNPOWERED  # close() leaves the device unpowered


def test_board_error_unpowers_and_resumes(tmp_path):
    rig = FakeRig(breaths=BREATHS, error_at=40.0)
    backend, got = _faulted_run(rig, tmp_path)
    _assert_safe_and_resumed(rig, backend, got, tmp_path, "board error 3 pressure-low")


def test_missing_ack_unpowers_and_resumes(tmp_path):
    rig = FakeRig(breaths=BREATHS, ignore_set_between=(40.0, 40.5))
    backend = _backend(rig, tmp_path)
    backend.set_mode(Mode.POWERED, {"onset": 0.35})
    got = []
    for _ in range(60):
        backend.apply({"onset": 0.35})
        got.append(backend.next_breath())
    backend.close()
    _assert_safe_and_resumed(rig, backend, got, tmp_path, "no ACK for SET")


def test_heartbeat_loss_unpowers_and_resumes(tmp_path):
    rig = FakeRig(breaths=BREATHS, silent_between=(40.0, 52.0))
    backend, got = _faulted_run(rig, tmp_path)
    _assert_safe_and_resumed(rig, backend, got, tmp_path, "no board heartbeat")


def test_stalled_breaths_unpower_and_resume(tmp_path):
    stalled = [(t + (45.0 if t > 40 else 0.0), y) for t, y in BREATHS]
    rig = FakeRig(breaths=stalled)
    backend, got = _faulted_run(rig, tmp_path, breath_timeout_s=20.0)
    _assert_safe_and_resumed(rig, backend, got, tmp_path, "no breath for")


def test_a_fault_past_the_limit_stops_cleanly(tmp_path):
    rig = FakeRig(breaths=BREATHS, silent_between=(30.0, 1e9))
    backend = _backend(rig, tmp_path, fault_limit_s=20.0)
    backend.set_mode(Mode.POWERED, {"onset": 0.35})
    with pytest.raises(RunError, match="rig fault for over 20 s"):
        for _ in range(100):
            backend.next_breath()
    backend.close()
    assert [c for _, c in rig.commands("MODE")][-2:] == ["MODE UNPOWERED", "MODE UNPOWERED"]


def test_the_optimizer_restarts_its_evaluation_after_a_fault(tmp_path):
    rig = FakeRig(breaths=[(1.0 + 3.0 * k, 5.0) for k in range(1200)], error_at=100.0)
    backend = _backend(rig, tmp_path)
    opt = KollerOptimizer(KollerSettings(tau_s=45.0), p_start=0.35)
    with records.RecordWriter(tmp_path / "b.jsonl") as writer:
        optimize(opt, backend, 600.0, writer)
    rows = list(records.read_records(tmp_path / "b.jsonl"))
    resumed = [r for r in rows if r["resumed"]]
    assert len(resumed) == 1 and resumed[0]["i"] == 1
    first_eval = next(r for r in rows if r["evaluated"])
    assert first_eval["breath"] > resumed[0]["breath"]
    sent = [float(c.split()[1]) for _, c in rig.commands("SET")]
    assert all(HARD_LIMITS[0] <= p <= HARD_LIMITS[1] for p in sent)


def test_a_heartbeat_from_before_the_mode_change_is_no_fault(tmp_path):
    rig = FakeRig(breaths=BREATHS)
    backend = _backend(rig, tmp_path)
    # The board beats OFF until it reads MODE POWERED; that beat may arrive after the command.
    rig.clock.t += 0.1
    backend.set_mode(Mode.POWERED, {"onset": 0.3})
    [backend.next_breath() for _ in range(3)]
    assert backend.faults == []
    rig.mode = proto.BoardMode.UNPOWERED  # the board's own watchdog tripped
    backend.next_breath()
    assert backend.faults == ["board reports mode UNPOWERED"]
