"""The pneumatic exoskeleton on the walker: masses, slack and sizing rules, and a short walk."""

import math

import mujoco
import numpy as np
import pytest

from bilo.errors import ConfigError
from sim.exo import ExoConfig
from sim.forceplate import GaitEvent
from sim.subjects import subject
from sim.walk import switch
from sim.walker import DEVICE_FIT_DEG, Walker, WalkerConfig

TICK_S = 0.008  # 4 physics steps of 2 ms


def test_device_adds_its_mass_and_tendons_only_when_worn() -> None:
    person = subject(0)
    bare, worn = Walker(person), Walker(person, exo=ExoConfig())
    assert bare.device is None and bare.model.ntendon == 0 and bare.model.nu == 6
    assert worn.model.ntendon == 2 and worn.model.nu == 8
    assert worn.model.body_mass.sum() - bare.model.body_mass.sum() == pytest.approx(2 * 2.02)
    # The cuff (three quarters) on the shank, the heel plate on the foot.
    shank, foot = bare.model.body("shank_r").id, bare.model.body("foot_l").id
    assert worn.model.body_mass[shank] - bare.model.body_mass[shank] == pytest.approx(1.515)
    assert worn.model.body_mass[foot] - bare.model.body_mass[foot] == pytest.approx(0.505)
    assert worn.model.nbody == bare.model.nbody
    # The muscle pulls 10.1 cm behind the ankle axis with the foot at 0 degrees.
    _, arm = worn.device.path_length(0.0)
    assert arm == pytest.approx(0.101, rel=1e-6)
    assert bare.exo_torque() == (0.0, 0.0)


def test_slack_at_150_kpa_up_to_the_slack_angle_and_sized_at_600_kpa() -> None:
    person = subject(3)
    walker = Walker(person, exo=ExoConfig())
    device, muscle = walker.device, walker.device.muscle
    for angle in range(-30, 26):
        path, _ = device.path_length(float(angle))
        assert muscle.tension(150e3, device.contraction(path)) == 0.0, angle
    path, _ = device.path_length(26.0)
    assert muscle.tension(150e3, device.contraction(path)) > 0.0
    # Sizing: at 15 degrees and 600 kPa, half of 1.6 N m/kg x body mass.
    path, arm = device.path_length(15.0)
    torque = arm * muscle.tension(600e3, device.contraction(path))
    assert torque == pytest.approx(0.5 * 1.6 * person.body.mass_kg, rel=1e-9)
    # A plantarflexed ankle (push-off) leaves even the ON muscle slack: it only ever pulls.
    path, _ = device.path_length(-10.0)
    assert muscle.tension(600e3, device.contraction(path)) == 0.0


@pytest.fixture(scope="module")
def short_walk() -> dict:
    """6 s unpowered, then 6 s powered at p = 0.3, subject 0, recorded every control tick."""
    walker = Walker(subject(0), exo=ExoConfig())
    records = {"unpowered": [], "powered": []}
    for mode in ("unpowered", "powered"):
        if mode == "powered":
            walker.set_device("powered", p=0.3)
        for _ in range(750):
            start = walker.time
            walker.step()
            device = walker.device
            phases = [device.controller.phase(side, start) for side in ("r", "l")]
            row = [start, *device.valves_on, *device.tension(), *walker.exo_torque()]
            row += [line.pressure for line in device.lines]
            row += [math.nan if s is None else s for s in phases]
            records[mode].append(row)
    qfrc = walker.data.qfrc_actuator.copy()
    return {
        "walker": walker,
        "unpowered": np.array(records["unpowered"]),
        "powered": np.array(records["powered"]),
        "qfrc": qfrc,
    }


def test_unpowered_device_never_pulls_over_strides(short_walk: dict) -> None:
    rows, walker = short_walk["unpowered"], short_walk["walker"]
    assert not walker.fell
    assert not rows[:, 1:3].any()  # valves never ON
    assert np.all(rows[:, 7:9] == 150e3)
    # From the first heel strike after the start-up (whose first push-off can swing the ankle
    # past the slack angle), exactly zero tension over every stride.
    walking = rows[:, 0] >= 2.0
    strides = [s for s in walker.gait.strides if s.start >= 2.0 and s.end <= 6.0]
    # Both legs' strides (the first after the start-up lasts about 1.5 s, the others 1.2 s).
    assert len(strides) >= 3 and {s.side for s in strides} == {"r", "l"}
    assert np.all(rows[walking, 3:5] == 0.0)


def test_powered_device_pulls_only_while_its_valve_is_on_after_the_delay(short_walk: dict) -> None:
    rows, walker = short_walk["powered"], short_walk["walker"]
    assert not walker.fell
    delay_ticks = math.ceil(0.028 / TICK_S)
    onsets = 0
    for leg in range(2):
        on, tension, torque = rows[:, 1 + leg] > 0, rows[:, 3 + leg], rows[:, 5 + leg]
        taut = tension > 0.0
        assert taut.sum() > 50
        # Pulling means plantarflexion torque, and only with the valve ON for the delay.
        assert np.all(torque[taut] < 0.0) and np.all(torque[~taut] == 0.0)
        for k in np.flatnonzero(taut):
            assert on[k - delay_ticks : k + 1].all(), rows[k, 0]
        for k in np.flatnonzero(on[1:] & ~on[:-1]) + 1:
            onsets += 1
            assert not taut[k : k + delay_ticks].any()
            # S crosses p = 0.3 at this tick: it was below at the previous one, and the valve
            # opens within one tick's phase advance (tick over the stride estimate, < 0.01).
            phase, before = rows[k, 9 + leg], rows[k - 1, 9 + leg]
            assert before < 0.3 <= phase < 0.3 + TICK_S / 0.7
        assert rows[on, 7 + leg].max() > 590e3
    assert onsets >= 5  # each leg's real stance, about every 1.8 s
    peak = -rows[:, 5:7].min() / walker.subject.body.mass_kg
    assert 0.5 < peak < 1.2


def test_joint_torques_are_the_persons_own(short_walk: dict) -> None:
    walker = short_walk["walker"]
    data, model = walker.data, walker.model
    own = walker.joint_torques()
    assert own.shape == (6,)
    assert np.array_equal(own, data.actuator_force[:6])
    # The ankle's generalised actuator force is the person's plus the device's.
    for side, i in (("r", 0), ("l", 1)):
        dof = model.joint(f"ankle_{side}").dofadr[0]
        assert short_walk["qfrc"][dof] == pytest.approx(own[2 + 3 * i] + walker.exo_torque()[i])
    mujoco.mj_forward(model, data)  # leaves the walk where it was


def test_onset_changes_at_the_next_tick_and_bad_modes_are_refused() -> None:
    walker = Walker(subject(1), exo=ExoConfig())
    with pytest.raises(ConfigError, match="actuation end needs a powered"):
        walker.set_device("unpowered", end=0.4)
    with pytest.raises(ValueError, match=r"p must be in \[0, 1\]"):
        walker.set_device("powered", p=1.5)
    with pytest.raises(ConfigError, match="p is given exactly"):
        walker.set_device("unpowered", p=0.3)
    walker.set_device("powered", p=0.2, end=0.5)
    walker.set_device("powered", p=0.45)
    assert walker.device.controller.p == 0.45 and walker.device.controller.end is None
    with pytest.raises(ConfigError, match="no exoskeleton"):
        Walker(subject(1)).set_device("unpowered")


def test_exo_config_refuses_bad_values_naming_the_field() -> None:
    with pytest.raises(ValueError, match="assist_fraction"):
        ExoConfig(assist_fraction=1.5)
    with pytest.raises(ValueError, match="slack_dorsiflexion_deg"):
        ExoConfig(slack_dorsiflexion_deg=40.0)


def test_scripted_gait_events_drive_the_valve_and_pressure_with_the_delay() -> None:
    """Right leg: heel strikes at 0 and 1 s (one 1 s stride), toe off at 1.62 s, known 4 ms
    later; the body stands still, only the device's logic and pneumatics run."""
    device = Walker(subject(0), exo=ExoConfig()).device
    device.set_mode("powered", p=0.6)
    device.events([GaitEvent(0.0, "r", "heel_strike"), GaitEvent(1.0, "r", "heel_strike")])
    ticks = [1.0 + TICK_S * k for k in range(120)]
    valve, pressure = [], []
    for t in ticks:
        if abs(t - 1.4) < 1e-9:
            device.controller.p = 0.35  # a new onset mid-stance, S = 0.4: taken at this tick
        if abs(t - 1.624) < 1e-9:
            device.events([GaitEvent(1.62, "r", "toe_off")])
        device.update(t)
        valve.append(device.valves_on[0])
        pressure.append(device.lines[0].pressure)
    on_ticks = [t for t, v in zip(ticks, valve, strict=True) if v]
    # ON from the tick the onset changed (S was already past it; p = 0.6 kept it OFF before).
    assert on_ticks[0] == pytest.approx(1.4)
    assert on_ticks[-1] == pytest.approx(1.616)  # the last tick before the toe off is known
    t_on, t_off = on_ticks[0] + 0.028, 1.624 + 0.028
    for t, p in zip(ticks, pressure, strict=True):
        if t < t_on:
            assert p == 150e3
        elif t <= t_off:
            assert p == pytest.approx(600e3 - 450e3 * math.exp(-(t - t_on) / 0.05), rel=1e-9)
        else:
            top = 600e3 - 450e3 * math.exp(-(t_off - t_on) / 0.05)
            assert p == pytest.approx(150e3 + (top - 150e3) * math.exp(-(t - t_off) / 0.05))
    assert not any(device.valves_on)


def test_the_device_is_fitted_to_each_persons_gait() -> None:
    # The tracking person's fit is the default device, the one its landscapes were measured with.
    assert WalkerConfig().fitted_exo() == ExoConfig()
    fitted = WalkerConfig(person="reflex").fitted_exo(0.3)
    sizing, slack = DEVICE_FIT_DEG["reflex"]
    assert (fitted.sizing_dorsiflexion_deg, fitted.slack_dorsiflexion_deg) == (sizing, slack)
    assert fitted.assist_fraction == 0.3


def test_a_shorter_strap_pulls_from_a_more_plantarflexed_ankle() -> None:
    person = subject(0)
    fit = WalkerConfig().fitted_exo(slack_dorsiflexion_deg=15.0)
    assert fit.slack_dorsiflexion_deg == 15.0 and fit.sizing_dorsiflexion_deg == 15.0
    long, short = (Walker(person, exo=c).device for c in (ExoConfig(), fit))
    # The muscle's free lengths do not depend on its section: the strap is shorter by the
    # path's lengthening from 15 to 25 degrees (about 10 degrees x 10 cm). The force rule gives
    # both the same torque at 15 degrees, where the short strap's muscle is stretched further:
    # a thinner one.
    lengthening = long.path_length(25.0)[0] - long.path_length(15.0)[0]
    assert 0.016 < lengthening < 0.018
    assert long.strap_m - short.strap_m == pytest.approx(lengthening, rel=1e-9)
    path, arm = long.path_length(15.0)
    for device in (long, short):
        torque = arm * device.muscle.tension(600e3, device.contraction(path))
        assert torque == pytest.approx(0.5 * 1.6 * person.body.mass_kg, rel=1e-9)
    assert short.muscle.radius_m < 0.8 * long.muscle.radius_m
    for device, slack in ((long, 25.0), (short, 15.0)):
        muscle = device.muscle
        path, _ = device.path_length(slack)
        assert muscle.tension(150e3, device.contraction(path)) == 0.0
        path, _ = device.path_length(slack + 0.5)
        assert muscle.tension(150e3, device.contraction(path)) > 0.0
    # At ON pressure the long strap's muscle is slack with the ankle at 0 degrees (it goes taut
    # at about 0.8), the short one's pulls there and until about 9 degrees of plantarflexion.
    on = 600e3
    assert long.muscle.tension(on, long.contraction(long.path_length(0.0)[0])) == 0.0
    assert short.muscle.tension(on, short.contraction(short.path_length(0.0)[0])) > 100.0
    assert short.muscle.tension(on, short.contraction(short.path_length(-8.0)[0])) > 0.0
    assert short.muscle.tension(on, short.contraction(short.path_length(-10.0)[0])) == 0.0


# Cases that fell (experiments/switch_robustness): subject 6 with the gains shipped before
# 2026-12-15; subject 5, 4 s after the jump, before the person took back at once the effort the
# device stopped giving (2026-12-21).
@pytest.mark.parametrize("number, hold_s", [(6, 200.0), (5, 300.0)])
def test_losing_the_assistance_at_once_does_not_trip_the_walker(number: int, hold_s: float) -> None:
    # Minutes at the most assisted onset, then at once none: the person's adapted feedforward
    # leaves it a weak push-off for a stride.
    config = WalkerConfig()
    walker = Walker(subject(number), config, exo=config.fitted_exo())
    outcome = switch(walker, 0.13, hold_s, 0.58, 20.0)
    assert not outcome.fell
    assert outcome.switched_at_s == pytest.approx(20.0 + hold_s, abs=0.2)
    assert walker.time == pytest.approx(40.0 + hold_s, abs=0.2)


def test_switching_the_assistance_on_mid_stance_does_not_trip_the_walker() -> None:
    # From 0.58, where the device never pulls, on at 0.365 0.3 s later.
    config = WalkerConfig()
    walker = Walker(subject(4), config, exo=config.fitted_exo())
    outcome = switch(walker, 0.58, 0.3, 0.365, 60.0)
    assert not outcome.fell
    assert walker.time >= 80.0


@pytest.mark.parametrize("at_heel_strike", [False, True])
def test_a_setting_taken_at_heel_strike_never_cuts_a_stance_short(at_heel_strike: bool) -> None:
    # Subject 0 powered at 0.13; the onset jumps to 0.45 while the right valve is ON at
    # S = 0.2-0.4. At once, that valve closes at the next tick, mid-stance; at heel strike, every
    # valve of the next 3 s closes only at its leg's toe off.
    walker = Walker(subject(0), exo=ExoConfig())
    walker.step(round(20.0 / TICK_S))
    walker.set_device("powered", 0.13)
    device = walker.device
    controller = device.controller
    walker.step(round(5.0 / TICK_S))
    while not (device.valves_on[0] and 0.2 < controller.phase("r", walker.time) < 0.4):
        walker.step()
    switched = walker.time
    walker.set_device("powered", 0.45, at_heel_strike=at_heel_strike)
    seen = len(walker.events)
    closes = []
    was = device.valves_on
    for _ in range(round(3.0 / TICK_S)):
        walker.step()
        closes += [
            (s, walker.time) for i, s in enumerate("rl") if was[i] and not device.valves_on[i]
        ]
        was = device.valves_on
    toe_offs = [(e.side, e.time) for e in walker.events[seen:] if e.kind == "toe_off"]
    assert not walker.fell and len(closes) >= 4
    # The plates know a toe off 10 ms after it (their debounce, in 8 ms ticks), and the valve
    # closes at the tick after: within four ticks.
    cut = [
        (side, t)
        for side, t in closes
        if not any(s == side and 0 < t - o <= 4 * TICK_S for s, o in toe_offs)
    ]
    if at_heel_strike:
        assert cut == []
    else:
        assert cut == [("r", pytest.approx(switched + TICK_S))]
