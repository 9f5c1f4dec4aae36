"""The tracking person's gait clock, without physics."""

import numpy as np
import pytest

from bilo.errors import ConfigError
from sim import reference
from sim.forceplate import GaitEvent
from sim.landscape import LandscapeConfig
from sim.person import (
    ANKLE,
    CONTRA_HEEL_STRIKE,
    DEG,
    FOOT,
    HIP,
    KNEE,
    KNEE_D,
    MAX_MOTOR_NOISE,
    MIN_STANCE,
    MOTOR_NOISE_TAU_S,
    PHASE_BINS,
    REFERENCE_OFFSETS,
    REFERENCE_TOE_OFF,
    STARTUP_S,
    TrackingGains,
    TrackingPerson,
    _drive,
)
from sim.walker import WalkerConfig


def _person(
    gains: TrackingGains | None = None,
    activation_s: float = 0.0,
    belt_gain: float = 0.0,
    **noise: object,
) -> TrackingPerson:
    return TrackingPerson(  # type: ignore[arg-type]
        mass_kg=72.0,
        thigh_m=0.44,
        shank_m=0.44,
        leg_length_m=0.95,
        stride_time_s=1.1,
        adapt_strides=20.0,
        gains=gains,
        activation_s=activation_s,
        belt_gain=belt_gain,
        tick_s=0.008,
        **noise,
    )


def test_motor_noise_is_a_torque_of_its_sd_and_correlation_time_on_each_joint() -> None:
    # The same person with and without noise, ticked through the same still pose: their
    # commands differ by the noise alone.
    quiet, noisy = _person(), _person(motor_noise=0.01, rng=np.random.default_rng(7))
    arrays = [(np.zeros(6), np.zeros((6, 10))) for _ in range(2)]
    for person, (ctrl, bias) in zip((quiet, noisy), arrays, strict=True):
        person.attach(ctrl, bias)
    qpos, qvel = np.zeros(9), np.zeros(9)
    qpos[1] = 0.95
    # None in the start-up, from the start pose (`STARTUP_S`); then on every tick.
    start = round(STARTUP_S / 0.008)
    ticks = start + 40_000
    noise = np.empty((ticks, 6))
    for k in range(ticks):
        for person in (quiet, noisy):
            person.control(0.008 * k, qpos, qvel, (400.0, 300.0), [], (0.0, 0.0))
        noise[k] = arrays[1][0] - arrays[0][0]
    assert not noise[:start].any() and noise[start].all()
    noise = noise[start:]
    # SD 0.01 M g L = 0.01 * 72 * 9.81 * 0.95 = 6.71 N m on every joint; 40,000 ticks of a
    # process correlated over 6.25 ticks hold about 3,200 independent draws (SE of the SD 1.3%).
    np.testing.assert_allclose(noise.std(axis=0), 6.71, rtol=0.06)
    # Correlated as exp(-lag / tau): at 6 ticks (48 ms) 0.383.
    lag = 6
    corr = [np.corrcoef(noise[:-lag, j], noise[lag:, j])[0, 1] for j in range(6)]
    np.testing.assert_allclose(corr, np.exp(-lag * 0.008 / MOTOR_NOISE_TAU_S), atol=0.06)
    # Independent between joints.
    assert np.abs(np.corrcoef(noise.T)[np.triu_indices(6, 1)]).max() < 0.1


def test_motor_noise_needs_a_generator_and_a_level_in_range() -> None:
    with pytest.raises(ConfigError, match="motor_noise needs the person's random generator"):
        _person(motor_noise=0.005)
    with pytest.raises(ConfigError, match=rf"motor_noise must be in \[0, {MAX_MOTOR_NOISE}\]"):
        _person(motor_noise=0.05, rng=np.random.default_rng(0))


def test_stance_reference_runs_on_time_since_heel_strike() -> None:
    person = _person()
    person.reset(0.0)
    # Right at heel strike at t = 0; the left leg struck half a stride earlier.
    assert person.reference_phase("r", 0.33) == pytest.approx(0.3)
    assert person.reference_phase("r", 5.0) == REFERENCE_TOE_OFF


def test_other_heel_strike_moves_stance_leg_to_push_off() -> None:
    person = _person()
    person.reset(0.0)
    person.stance["l"] = False
    person.last_to["l"] = 0.05
    # The left heel lands early, at 40% of the right leg's stride: the right leg's references
    # go on from the other heel strike's normative phase, not from 40%.
    person._heel_strike("l", 0.44)
    assert person.reference_phase("r", 0.44) == pytest.approx(CONTRA_HEEL_STRIKE)
    assert person.reference_phase("r", 0.455) == pytest.approx(CONTRA_HEEL_STRIKE + 0.015 / 1.1)
    # A late other heel strike changes nothing: the leg's own clock is further on.
    person.reset(0.0)
    person.stance["l"] = False
    person._heel_strike("l", 0.66)
    assert person.reference_phase("r", 0.66) == pytest.approx(0.6)


def test_reference_offsets_move_the_persons_own_curves() -> None:
    zero = dict.fromkeys(REFERENCE_OFFSETS, 0.0)
    normative = _person(TrackingGains(**zero))._tables
    own = _person(
        TrackingGains(
            **{
                **zero,
                "knee_ref_mean_deg": 2.0,
                "knee_ref_cos1_deg": 1.0,
                "ankle_ref_sin2_deg": 3.0,
            }
        )
    )
    tables = own._tables
    quarter = PHASE_BINS // 4  # s = 0.25: cos(2 pi s) = 0, sin(4 pi s) = 0
    eighth = PHASE_BINS // 8  # s = 0.125: sin(4 pi s) = 1
    assert tables[KNEE, 0] - normative[KNEE, 0] == pytest.approx(3.0 * DEG)
    assert tables[KNEE, quarter] - normative[KNEE, quarter] == pytest.approx(2.0 * DEG)
    # d/ds of cos(2 pi s) at s = 0.25 is -2 pi: the derivative row is per stride.
    assert tables[KNEE_D, quarter] - normative[KNEE_D, quarter] == pytest.approx(-2 * np.pi * DEG)
    assert tables[ANKLE, eighth] - normative[ANKLE, eighth] == pytest.approx(3.0 * DEG)
    # The swing foot's pitch follows the own angles: hip - knee + ankle.
    assert tables[FOOT, 0] - normative[FOOT, 0] == pytest.approx(-3.0 * DEG)
    assert tables[FOOT, eighth] - normative[FOOT, eighth] == pytest.approx(
        (3.0 - 2.0 - np.cos(np.pi / 4)) * DEG
    )
    np.testing.assert_array_equal(tables[HIP], normative[HIP])
    # Zero offsets are Winter's curves.
    np.testing.assert_allclose(normative[KNEE], reference.KNEE.table(PHASE_BINS) * DEG)


def _tick(person: TrackingPerson, time: float, events: list[GaitEvent]) -> None:
    # Right hip extended and left hip flexed: the left ankle is ahead of the right.
    qpos = np.array([0.0, 0.0, 0.0, -0.3, 0.1, 0.0, 0.3, 0.1, 0.0])
    person.control(time, qpos, np.zeros(9), (0.0, 500.0), events, (0.0, 0.0))


def test_toe_off_before_the_other_heel_strike_starts_the_swing_at_that_strike() -> None:
    person = _person()
    person.reset(0.0)
    person.stance["l"] = False
    person.last_to["l"] = 0.0
    # The right foot leaves the floor while the left is still in the air: the right leg keeps
    # stance control (the body has no other support) ...
    _tick(person, 0.60, [GaitEvent(0.60, "r", "toe_off")])
    assert person.stance == {"r": True, "l": False}
    # ... and swings as soon as the left heel strike is accepted.
    _tick(person, 0.62, [GaitEvent(0.62, "l", "heel_strike")])
    assert person.stance == {"r": False, "l": True}
    assert person.last_to["r"] == 0.62


def test_loaded_stance_foot_does_not_swing() -> None:
    person = _person()
    person.reset(0.0)
    person.stance["l"] = False
    person.last_to["l"] = 0.0
    _tick(person, 0.62, [GaitEvent(0.62, "l", "heel_strike")])
    assert person.stance == {"r": True, "l": True}
    # A toe-brushing blip (toe off, then heel strike again) leaves the leg loaded and in stance.
    _tick(person, 0.70, [GaitEvent(0.69, "r", "toe_off"), GaitEvent(0.70, "r", "heel_strike")])
    assert person.stance["r"]


def test_foot_that_leaves_the_floor_early_in_stance_has_bounced() -> None:
    person = _person()
    person.reset(0.0)
    settled = MIN_STANCE * 1.1
    # The right heel struck at t = 0; its foot leaves the floor before MIN_STANCE of the stride:
    # the leg stays in stance ...
    _tick(person, 0.5 * settled, [GaitEvent(0.5 * settled, "r", "toe_off")])
    assert person.stance == {"r": True, "l": True}
    # ... and swings once that time is past with the foot still off the floor.
    _tick(person, settled + 0.01, [])
    assert person.stance == {"r": False, "l": True}
    assert person.last_to["r"] == settled + 0.01
    # A foot that lands again before then stays in stance.
    person.reset(0.0)
    _tick(person, 0.3 * settled, [GaitEvent(0.3 * settled, "r", "toe_off")])
    _tick(person, 0.6 * settled, [GaitEvent(0.6 * settled, "r", "heel_strike")])
    _tick(person, settled + 0.01, [])
    assert person.stance == {"r": True, "l": True}


def test_feedforward_takes_back_at_once_the_effort_a_device_stops_giving() -> None:
    person = _person()  # adapt_strides 20: rate 0.05; reflex_unloading 0.5
    normative = person._moment.copy()  # plantarflexion negative
    device = -10.0 * (normative < 0)  # N m of plantarflexion in the bins that have any
    # A stride with the device: the feedforward relaxes 5% of the way to the normative moment
    # less half the device's torque (the reflex takes the other half at once), never to a
    # dorsiflexor moment.
    person._exo_sum[0] = device
    person._exo_count[0] = 1.0
    person._adapt("r")
    target = np.minimum(normative + 5.0 * (normative < 0), 0.0)
    np.testing.assert_allclose(person._ff[0], normative + 0.05 * (target - normative))
    assert np.all(person._ff[0] > normative - 1e-12) and np.any(person._ff[0] > normative + 0.2)
    np.testing.assert_array_equal(person._ff[1], normative)
    # A stride without it: back to the normative moment at the next heel strike, not by 5%.
    person._adapt("r")
    np.testing.assert_array_equal(person._ff[0], normative)


def test_push_off_scales_with_the_speed_error_and_a_fading_startup() -> None:
    person = _person(TrackingGains(push_off=0.6, speed_push_gain=0.5, startup_push=1.0))
    person.reset(2.0)
    # At the target speed only the start-up adds: all of it at reset, half of it 5 s later.
    assert person.push_scale(2.0) == pytest.approx(1.2)
    assert person.push_scale(2.0 + 0.5 * STARTUP_S) == pytest.approx(0.9)
    assert person.push_scale(2.0 + STARTUP_S) == pytest.approx(0.6)
    assert person.push_scale(100.0) == pytest.approx(0.6)
    # 0.2 m/s slower than the target pushes 10% harder; faster, less.
    person._speed = person.target_speed - 0.2
    assert person.push_scale(100.0) == pytest.approx(0.66)
    person._speed = person.target_speed + 0.2
    assert person.push_scale(100.0) == pytest.approx(0.54)


def test_the_activation_lag_is_a_first_order_lag_per_tick() -> None:
    drive = np.zeros(2)
    seen = []
    for _ in range(3):
        _drive(drive, 0, -8.0, 0.25)
        seen.append(drive[0])
    np.testing.assert_allclose(seen, [-2.0, -3.5, -4.625])
    assert drive[1] == 0.0
    # Following at once is the target itself, not a sum that rounds.
    _drive(drive, 1, -0.1, 1.0)
    assert drive[1] == -0.1


@pytest.mark.parametrize("lag", [0.0, 0.025])
def test_the_ankle_command_follows_the_reflex_unloading_through_the_lag(lag: float) -> None:
    person = _person(activation_s=lag)
    ctrl, bias = np.zeros(6), np.zeros((6, 10))
    person.attach(ctrl, bias)
    person.reset(0.0)
    # The right leg at 45% of its stance-phase references, pushing off; the same instant every
    # tick, so that only the device's torque changes what the person commands.
    at = 0.45 * 1.1

    def tick(exo: float) -> float:
        person.control(at, np.zeros(9), np.zeros(9), (400.0, 400.0), [], (exo, exo))
        return float(ctrl[2])

    for _ in range(300):
        settled = tick(0.0)
    # 20 N m of device plantarflexion: the reflex unloads half of it, 10 N m less plantarflexion
    # commanded, at once without a lag, by 1 - (1 - f)^k after k ticks with one.
    follow = 1.0 if lag == 0.0 else 1.0 - np.exp(-0.008 / lag)
    for k in range(1, 6):
        assert tick(-20.0) - settled == pytest.approx(10.0 * (1.0 - (1.0 - follow) ** k))
    assert settled < -30.0


def test_an_activation_lag_out_of_range_or_on_the_reflex_person_is_refused() -> None:
    with pytest.raises(ConfigError, match=r"activation_s must be in \[0, 0.2\]"):
        WalkerConfig(activation_s=0.5)
    with pytest.raises(ConfigError, match="activation_s is the tracking person's"):
        WalkerConfig(person="reflex", activation_s=0.02)
    assert LandscapeConfig(activation_s=0.02).walker_config.activation_s == 0.02


def test_keeping_a_place_on_the_belt_pushes_harder_the_further_behind() -> None:
    person = _person(TrackingGains(push_off=0.6, speed_push_gain=0.5, startup_push=1.0), 0.0, 2.0)
    person.reset(0.0)
    at = 100.0
    person._speed = person.target_speed
    # 0.1 m behind at 2 per metre: a fifth of the push-off more; ahead, less.
    person._behind = 0.1
    assert person.push_scale(at) == pytest.approx(0.6 * 1.2)
    person._behind = -0.1
    assert person.push_scale(at) == pytest.approx(0.6 * 0.8)
    # Knocked far back, bounded, instead of winding up; pushed far ahead, eased by less.
    person._behind = 10.0
    assert person.push_scale(at) == pytest.approx(0.6 * 1.5)
    person._behind = -10.0
    assert person.push_scale(at) == pytest.approx(0.6 * 0.75)


def test_the_distance_behind_the_belt_is_counted_from_the_end_of_the_start_up() -> None:
    person = _person(belt_gain=1.0)
    person.attach(np.zeros(6), np.zeros((6, 10)))
    person.reset(0.0)
    qvel = np.zeros(9)
    # Walking steadily 0.1 m/s slower than the belt: nothing is counted in the start-up, then
    # 0.1 m per second (the stride-averaged speed has long caught up: its time constant is a
    # stride, 1.1 s).
    qvel[0] = person.target_speed - 0.1
    ticks = round((STARTUP_S + 5.0) / 0.008)
    for k in range(1, ticks + 1):
        person.control(k * 0.008, np.zeros(9), qvel, (400.0, 400.0), [], (0.0, 0.0))
        if k * 0.008 < STARTUP_S - 1e-9:
            assert person.behind_m == 0.0
    assert person.behind_m == pytest.approx(0.5, rel=2e-3)


def test_a_belt_gain_out_of_range_or_on_the_reflex_person_is_refused() -> None:
    with pytest.raises(ConfigError, match=r"belt_gain must be in \[0, 5\]"):
        WalkerConfig(belt_gain=-1.0)
    with pytest.raises(ConfigError, match=r"belt_gain must be in \[0, 5\]"):
        _person(belt_gain=6.0)
    with pytest.raises(ConfigError, match="belt_gain is the tracking person's"):
        WalkerConfig(person="reflex", belt_gain=1.0)
    assert LandscapeConfig(belt_gain=1.0).walker_config.belt_gain == 1.0
