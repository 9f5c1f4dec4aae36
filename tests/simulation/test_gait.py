"""Stride figures from force-plate events and the person's joint mechanics (`sim.gait`)."""

import math

import pytest

from sim.forceplate import GaitEvent
from sim.gait import JOINT_WORK, GaitRecorder, summarize

DT = 0.01


def _stride(recorder: GaitRecorder, start: float, stance: tuple, swing: tuple) -> None:
    """One right stride of 1 s: 60 ticks of `stance` (torques, velocities), then toe off and 40
    ticks of `swing`; the left leg never lands, so only the right one has strides."""
    recorder.events([GaitEvent(start, "r", "heel_strike")])
    for _ in range(60):
        recorder.sample(DT, stance[0], _powers(*stance), (0.0, 0.0), (False, False))
    recorder.events([GaitEvent(start + 0.6, "r", "toe_off")])
    for _ in range(40):
        recorder.sample(DT, swing[0], _powers(*swing), (0.0, 0.0), (False, False))


def _powers(torques: list[float], velocities: list[float]) -> list[float]:
    return [t * v for t, v in zip(torques, velocities, strict=True)]


def test_joint_work_is_split_by_phase_and_sign() -> None:
    recorder = GaitRecorder()
    # Stance: hip +10 W, knee -10 W, ankle +20 W (a plantarflexion moment while plantarflexing).
    stance = ([10.0, 5.0, -20.0, 0, 0, 0], [1.0, -2.0, -1.0, 0, 0, 0])
    # Swing: hip -4 W, knee +3 W, ankle still.
    swing = ([-4.0, 3.0, 0.0, 0, 0, 0], [1.0, 1.0, 0.0, 0, 0, 0])
    _stride(recorder, 0.0, stance, swing)
    _stride(recorder, 1.0, stance, swing)
    recorder.events([GaitEvent(2.0, "r", "heel_strike")])
    strides = recorder.window(0.0)
    assert len(strides) == 2
    assert strides[0].toe_off_fraction == pytest.approx(0.6)
    work = summarize(strides, mass_kg=2.0).joint_work_j_per_kg
    expected = {
        "hip": (6.0, 0.0, 0.0, 1.6),
        "knee": (0.0, 6.0, 1.2, 0.0),
        "ankle": (12.0, 0.0, 0.0, 0.0),
    }
    for joint, values in expected.items():
        assert work[joint] == pytest.approx(
            {name: v / 2.0 for name, v in zip(JOINT_WORK, values, strict=True)}, abs=1e-12
        )


def test_no_strides_give_nan_work() -> None:
    work = summarize([], 70.0).joint_work_j_per_kg
    assert set(work) == {"hip", "knee", "ankle"}
    assert all(math.isnan(v) for joint in work.values() for v in joint.values())
