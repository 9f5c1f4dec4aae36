"""Walking: gait events against the simulator's contacts, and short walks of two subjects.

These are the CI walks (about 60 simulated seconds per subject); the 60-minute walks are
`experiments/walk_benchmark/`.
"""

import numpy as np
import pytest

from bilo.errors import ConfigError
from sim.eventcheck import check_events
from sim.subjects import subject
from sim.walk import BARE_BURST_TICKS, BareClock, WalkConfig, push, walk
from sim.walker import Walker, WalkerConfig

pytestmark = pytest.mark.slow


def test_force_plate_events_match_true_contact_changes() -> None:
    walker = Walker(subject(0))
    check = check_events(walker, 60.0)
    assert not walker.fell
    assert check.true_events > 80
    # One event per true change, none doubled or missed, each within 20 ms.
    assert check.ok, check
    # Contact runs under 20 ms are merged, not reported as events. With the present gains they
    # come at push-off (the toe leaves the floor and touches it again for a few milliseconds just
    # before toe off), in most strides but not more than once per stride of a leg. A brush is two
    # runs (the short lift and the short touch) and a leg's stride two true events, so at most
    # one brush per stride of a leg is as many blips as true events (subject 0 over 10 minutes:
    # 1344 against 2036).
    assert check.blips <= check.true_events


def test_bare_clock_steps_a_copy_of_the_walk_after_each_chunk() -> None:
    walker = Walker(subject(0))
    walker.step(100)
    qpos, qvel, time = walker.data.qpos.copy(), walker.data.qvel.copy(), walker.time
    clock = BareClock(walker)
    clock.chunk_done()
    assert clock.steps == BARE_BURST_TICKS * walker.config.ticks
    clock.chunk_done()
    assert clock.steps == 2 * BARE_BURST_TICKS * walker.config.ticks
    assert clock.spent_s > clock.seconds > 0.0
    # The burst stepped its own copy: the walk is where it was.
    np.testing.assert_array_equal(walker.data.qpos, qpos)
    np.testing.assert_array_equal(walker.data.qvel, qvel)
    assert walker.time == time


@pytest.fixture(scope="module", params=[0, 5])
def minute_walk(request: pytest.FixtureRequest) -> dict:
    """One scored minute (after the 20 s warm-up) of subjects 0 and 5, unassisted."""
    return walk(WalkConfig(subject=request.param, minutes=1.0))


def test_short_walk_does_not_fall_and_runs_fast(minute_walk: dict) -> None:
    assert not minute_walk["fell"] and not minute_walk["diverged"]
    assert minute_walk["strides"] > 40
    assert 1.05 <= minute_walk["speed_mps"] <= 1.25
    assert minute_walk["realtime_factor"] >= 60.0
    assert minute_walk["steps_per_s"] >= 0.5 * minute_walk["bare_steps_per_s"]


def test_short_walk_speed_and_stride_time_are_human(minute_walk: dict) -> None:
    assert 1.15 <= minute_walk["speed_mps"] <= 1.25
    assert 0.95 <= minute_walk["stride_time_s"] <= 1.25


def test_short_walk_toe_off_is_human(minute_walk: dict) -> None:
    assert 0.58 <= minute_walk["toe_off_fraction"] <= 0.68


def test_short_walk_ankle_moment_and_power_are_human(minute_walk: dict) -> None:
    assert 1.2 <= minute_walk["peak_ankle_moment_nm_per_kg"] <= 1.8
    assert 2.0 <= minute_walk["peak_ankle_power_w_per_kg"] <= 4.5


def test_short_walk_net_metabolic_power_is_human(minute_walk: dict) -> None:
    assert 2.5 <= minute_walk["metabolic_net_w_per_kg"] <= 4.5
    # The rigid-joint formula, without the tendon, gives for people's normative joint powers
    # about 5-6.6 W/kg (physiology.md): this walker's joints do about a person's work.
    assert 5.0 <= minute_walk["metabolic_raw_rigid_net_w_per_kg"] <= 6.6


def test_where_the_work_goes_adds_up(minute_walk: dict) -> None:
    shares = minute_walk["metabolic_net_by_joint_w_per_kg"]
    assert sum(shares.values()) == pytest.approx(minute_walk["metabolic_net_w_per_kg"], rel=1e-9)
    # The strides' joint work (one leg per stride) through the rigid-joint formula, for two legs
    # over a stride time, is the rigid-joint figure the metabolic model summed tick by tick.
    work = minute_walk["joint_work_j_per_kg_per_stride"]
    positive = sum(w["stance_positive"] + w["swing_positive"] for w in work.values())
    negative = sum(w["stance_negative"] + w["swing_negative"] for w in work.values())
    raw = 2.0 * (positive / 0.25 + negative / 1.2) / minute_walk["stride_time_s"]
    assert raw == pytest.approx(minute_walk["metabolic_raw_rigid_net_w_per_kg"], rel=0.03)
    # As in people (Winter 1991): the ankle's positive work is its push-off, in stance.
    assert work["ankle"]["stance_positive"] > 10.0 * work["ankle"]["swing_positive"]


def test_swing_knee_absorbs(minute_walk: dict) -> None:
    # Winter (1991): the knee's swing work is the braking of the shank, before and after
    # mid-swing.
    knee = minute_walk["joint_work_j_per_kg_per_stride"]["knee"]
    assert knee["swing_negative"] > 10.0 * knee["swing_positive"]


def test_a_state_that_turns_nan_is_a_divergence_and_ends_the_walk() -> None:
    walker = Walker(subject(0))
    walker.step(10)
    assert not walker.fell and not walker.diverged
    # MuJoCo resets such a state to the model's and goes on: the walker must not.
    walker.data.qvel[3] = np.nan
    walker.step(5)
    assert walker.fell and walker.diverged
    time = walker.time
    walker.step(5)
    assert walker.time == time


def test_walking_speed_does_not_drift() -> None:
    # A push-off that rises with speed above the target is a positive feedback: an earlier
    # controller drove walkers from 1.2 to 1.3-1.4 m/s within a minute (sim/person.py). Subject
    # 5, the fastest of 0-7, keeps its speed minute after minute.
    walker = Walker(subject(5))
    x = []
    for t in (20.0, 80.0, 140.0, 200.0):
        while walker.time < t - 1e-9:
            walker.step(250)
        x.append(float(walker.data.qpos[0]))
    assert not walker.fell
    speeds = np.diff(x) / 60.0
    assert np.all((speeds >= 1.15) & (speeds <= 1.25))
    assert np.ptp(speeds) < 0.01


def test_a_person_keeping_its_place_on_the_belt_walks_at_the_belts_speed() -> None:
    # Subject 0 in the idle device keeps a pace of its own about 3% below the belt's 1.2 m/s
    # (1.195 without it); keeping its place on the belt (`belt_gain`), it walks at the belt's
    # speed once the place is taken, its lag behind that place steady, not growing.
    speeds = {}
    for gain in (0.0, 1.0):
        config = WalkerConfig(belt_gain=gain)
        walker = Walker(subject(0), config, exo=config.fitted_exo())
        x = []
        for t in (40.0, 60.0, 80.0):
            while walker.time < t - 1e-9:
                walker.step(250)
            x.append(float(walker.data.qpos[0]))
        assert not walker.fell
        speeds[gain] = np.diff(x) / 20.0
    assert np.all(speeds[0.0] < 1.18)
    assert np.all(np.abs(speeds[1.0] - 1.2) < 0.003)
    assert 0.0 < walker.person.behind_m < 0.5


def test_ankle_does_most_late_stance_positive_work(minute_walk: dict) -> None:
    share = minute_walk["late_stance_positive_work_share"]
    assert share["ankle"] > max(share["hip"], share["knee"])


@pytest.fixture(scope="module")
def unpowered_walk() -> dict:
    """Subject 1 wearing the device unpowered: the unassisted reference of the powered walks."""
    return walk(WalkConfig(subject=1, exo="unpowered", minutes=0.5))


def test_unpowered_device_walks_and_never_pulls(unpowered_walk: dict) -> None:
    assert not unpowered_walk["fell"]
    # Issue 3's 1.15-1.25 m/s is for walking without the device; wearing its 2 kg per leg the
    # person walks a little slower (subjects 0-7 over an hour at p = 0.60, where it never pulls:
    # 1.126-1.168 m/s, against 1.163-1.205 without it; experiments/walk_benchmark).
    assert 1.1 <= unpowered_walk["speed_mps"] <= 1.25
    assert unpowered_walk["exo_peak_torque_nm_per_kg"] == 0.0


# Onsets 0.10 and 0.45: the valve's window runs from p to the force plates' toe off (0.56-0.59
# of the stride when powered), so from about 0.5 on the device never pulls.
@pytest.mark.parametrize("p", [0.10, 0.45])
def test_walker_keeps_walking_with_the_powered_device(unpowered_walk: dict, p: float) -> None:
    assisted = walk(WalkConfig(subject=1, exo="powered", p=p, minutes=0.5))
    assert not assisted["fell"]
    # The person keeps its speed: subjects 0-7 over an hour at p = 0.10 walk 1.11-1.17 m/s for
    # 1.13-1.17 at 0.60, where the device never pulls (experiments/walk_benchmark).
    assert 1.1 <= assisted["speed_mps"] <= 1.25
    if p < 0.3:
        # A long ON window: the pressure is full through late-stance dorsiflexion, and the
        # person's own peak moment drops (by 36-43% at p = 0.3 for subjects 0-7).
        assert 0.7 <= assisted["exo_peak_torque_nm_per_kg"] <= 1.0
        assert (
            assisted["peak_ankle_moment_nm_per_kg"]
            < unpowered_walk["peak_ankle_moment_nm_per_kg"] - 0.3
        )
    else:
        # Late onset: the muscle fills while the ankle already plantarflexes.
        assert 0.2 <= assisted["exo_peak_torque_nm_per_kg"] <= 0.6


@pytest.mark.parametrize("dv", [0.1, -0.1])
def test_walker_recovers_from_a_small_push(dv: float) -> None:
    """A 0.1 s shove worth 0.1 m/s of whole-body velocity, either way, at two moments of the
    stride (`experiments/push_recovery/`: every subject 0-7 recovers at all six moments tried)."""
    for at_s in (20.0, 20.4):
        person = subject(0)
        walker = Walker(person)
        outcome = push(walker, dv * person.body.mass_kg, at_s, after_s=8.0)
        assert not outcome.fell, (at_s, outcome)
        assert walker.time == pytest.approx(at_s + 8.0, abs=0.2)


def test_a_large_push_topples_the_walker() -> None:
    person = subject(0)
    walker = Walker(person)
    outcome = push(walker, 1.0 * person.body.mass_kg, 20.0, after_s=8.0)
    assert not outcome.fell_before and outcome.fell
    assert outcome.fell_s_after is not None and outcome.fell_s_after < 3.0
    assert outcome.pushed_at_s == pytest.approx(20.0, abs=0.01)
    assert 0.0 <= outcome.phase < 1.0
    with pytest.raises(ConfigError, match=r"duration_s must be in \(0"):
        push(Walker(person), 1.0, 20.0, duration_s=0.0)


def test_walk_is_deterministic() -> None:
    first = walk(WalkConfig(subject=2, minutes=0.2))
    second = walk(WalkConfig(subject=2, minutes=0.2))
    keys = ["speed_mps", "stride_time_s", "metabolic_net_w_per_kg", "physics_steps"]
    assert [first[k] for k in keys] == [second[k] for k in keys]
    assert np.isfinite(first["metabolic_gross_w_per_kg"])
