"""The simulated subject walking: body, force plates, person and (optionally) the exoskeleton.

`Walker` steps physics in blocks of `substeps` MuJoCo steps per control tick; the person's PD law
runs inside every physics step (affine actuator bias) while its targets and feedforward change at
the control rate, like a nervous system that updates commands far more slowly than muscles
respond. Walking is on level ground with the speed regulated to 1.2 m/s by the person.

With `exo=ExoConfig()` the subject wears the seed's ankle exoskeletons (`sim.exo`: mass, tendon
and pneumatic muscle), unpowered until `set_device("powered", p)`; the person feels the device's
torque through `Person.control`, and `joint_torques` stays the person's own.
"""

import math
from dataclasses import dataclass
from typing import Literal

import mujoco
import numpy as np

from bilo.errors import ConfigError
from bilo.validation import check_int, check_range
from sim import calibration, reference
from sim.body import SIDES, add_exoskeleton, build_spec
from sim.exo import DeviceMode, ExoConfig, Exoskeleton
from sim.forceplate import DetectorConfig, ForcePlates, GaitEvent
from sim.gait import GaitRecorder
from sim.metabolics import MetabolicConfig, MetabolicModel
from sim.meter import JointMeter
from sim.person import (
    DEG,
    MAX_ACTIVATION_S,
    MAX_BELT_GAIN,
    MAX_MOTOR_NOISE,
    PHASE_BINS,
    Person,
    TrackingGains,
    TrackingPerson,
)
from sim.reflex import ReflexGains, ReflexPerson
from sim.subjects import Subject

# The tag of the motor noise's random stream (`WalkerConfig.motor_noise`), apart from the
# subjects' own (`sim.subjects`).
NOISE_STREAM = 0xB110_0004
# Preferred stride time at 1.2 m/s for the nominal subject (Winter 1991: natural cadence about
# 105 steps/min), scaled with the square root of leg length (dynamic similarity, Alexander 1984).
NOMINAL_STRIDE_S = 1.10
NOMINAL_LEG_M = 0.530 * 1.794
# Late stance, for the share of positive joint work: from 40% of the stride to toe off.
LATE_STANCE = 0.4


PersonKind = Literal["tracking", "reflex"]
# Control ticks of each person, in physics steps of the model's 2 ms: the tracking person's PD
# law runs inside every physics step, so 8 ms ticks suffice; the reflex person's 5 ms hip delay
# and its muscles' dynamics need 4 ms (at 8 ms it falls within seconds).
DEFAULT_SUBSTEPS = {"tracking": 4, "reflex": 2}
MAX_SUBSTEPS = {"tracking": 20, "reflex": 2}
# The exoskeleton as a lab fits it to the wearer (`ExoConfig`'s sizing and slack angles, deg):
# its force rule holds at the person's peak stance dorsiflexion, and its strap is slack up to a
# few degrees beyond the person's largest dorsiflexion in steady gait, so that the unpowered
# device never brakes the swing. The tracking person's 15 degrees were its peak late-stance
# dorsiflexion before the gait was retuned; since then it reaches 18-19.5 (the mean per-stride
# peak, subjects 0-7, with the gains of 2026-12-14 and 2026-12-15 alike), where the device pulls
# more than the sizing rule says, and stays inside the strap's slack. The reflex person
# dorsiflexes to 1-2 degrees in stance and 8-11 in swing (the mean of each swing's peak;
# subjects 0-7, `experiments/reflex_search/README.md`), further in the start-up's first steps:
# with the strap slack only up to 15 degrees subject 6 fell within 1 s.
DEVICE_FIT_DEG = {"tracking": (15.0, 25.0), "reflex": (2.0, 17.0)}


@dataclass(frozen=True)
class WalkerConfig:
    """How the walker is run.

    Attributes:
        person: the gait controller: "tracking" (`sim.person.TrackingPerson`, route (a) of
            issue 3) or "reflex" (`sim.reflex.ReflexPerson`, muscles and reflexes, route (b)).
        substeps: physics steps per control tick; None for the person's default
            (`DEFAULT_SUBSTEPS`).
        fall_height: the hip falling below this fraction of the leg length is a fall.
        activation_s: the tracking person's plantarflexor activation lag, s
            (`sim.person.TrackingPerson`; 0: none, the shipped walker's).
        belt_gain: how hard the tracking person keeps its place on the treadmill's belt, of
            the push-off per metre behind (`sim.person.TrackingPerson`; 0: it keeps its own
            pace, the shipped walker's).
        motor_noise: the tracking person's torque fluctuations, of M g L
            (`sim.person.TrackingPerson`; 0: none, the shipped walker's).
        noise_seed: which draw of those fluctuations the walk gets (its generator is seeded by
            the subject's number and this).
    """

    person: PersonKind = "tracking"
    substeps: int | None = None
    fall_height: float = 0.7
    activation_s: float = 0.0
    belt_gain: float = 0.0
    motor_noise: float = 0.0
    noise_seed: int = 0

    def __post_init__(self) -> None:
        if self.person not in DEFAULT_SUBSTEPS:
            raise ConfigError(f"person must be tracking or reflex (got {self.person!r})")
        if self.substeps is None:
            # Frozen: the resolved default is stored once, so readers always see an int.
            object.__setattr__(self, "substeps", DEFAULT_SUBSTEPS[self.person])
        check_int("substeps", self.substeps, 1, MAX_SUBSTEPS[self.person])
        check_range("fall_height", self.fall_height, 0.3, 0.95)
        check_range("activation_s", self.activation_s, 0.0, MAX_ACTIVATION_S)
        if self.activation_s and self.person != "tracking":
            raise ConfigError(
                "activation_s is the tracking person's; the reflex person's muscles have "
                f"activation dynamics of their own (got person {self.person!r})"
            )
        check_range("belt_gain", self.belt_gain, 0.0, MAX_BELT_GAIN)
        if self.belt_gain and self.person != "tracking":
            raise ConfigError(
                "belt_gain is the tracking person's; the reflex person walks at the pace its "
                f"reflexes give (got person {self.person!r})"
            )
        check_range("motor_noise", self.motor_noise, 0.0, MAX_MOTOR_NOISE)
        if self.motor_noise and self.person != "tracking":
            raise ConfigError(f"motor_noise is the tracking person's (got person {self.person!r})")
        check_int("noise_seed", self.noise_seed, 0, 2**63 - 1)

    @property
    def ticks(self) -> int:
        """Physics steps per control tick (`substeps`, resolved)."""
        assert self.substeps is not None
        return self.substeps

    def fitted_exo(
        self, assist_fraction: float = 0.5, slack_dorsiflexion_deg: float | None = None
    ) -> ExoConfig:
        """The exoskeleton fitted to this person's gait (`DEVICE_FIT_DEG`), its strap slack up
        to `slack_dorsiflexion_deg` instead where given (`ExoConfig.slack_dorsiflexion_deg`: a
        lab's fitting choice, which the seed does not report)."""
        sizing, slack = DEVICE_FIT_DEG[self.person]
        if slack_dorsiflexion_deg is not None:
            slack = slack_dorsiflexion_deg
        return ExoConfig(
            assist_fraction=assist_fraction,
            sizing_dorsiflexion_deg=sizing,
            slack_dorsiflexion_deg=slack,
        )


class Walker:
    """One subject walking; see the module docstring."""

    def __init__(
        self,
        subject: Subject,
        config: WalkerConfig | None = None,
        gains: TrackingGains | ReflexGains | None = None,
        exo: ExoConfig | None = None,
        detector: DetectorConfig | None = None,
        metabolic: MetabolicConfig | None = None,
        person: Person | None = None,
    ) -> None:
        self.subject = subject
        self.config = config or WalkerConfig()
        spec = build_spec(subject.body)
        if exo is not None:
            add_exoskeleton(
                spec, subject.body, exo.cuff_share * exo.mass_kg, (1 - exo.cuff_share) * exo.mass_kg
            )
        self.model = spec.compile()
        self.data = mujoco.MjData(self.model)
        self.plates = ForcePlates(self.model, detector)
        body = subject.body
        stride = NOMINAL_STRIDE_S * math.sqrt(body.leg_length / NOMINAL_LEG_M)
        # `person` replaces the configured controller (any `Person`); `gains` tune the
        # configured one, and must be of its kind.
        self.person: Person
        reflex = self.config.person == "reflex"
        if gains is not None and isinstance(gains, ReflexGains) != reflex:
            raise ConfigError(
                f"gains are {type(gains).__name__} but the person is {self.config.person}"
            )
        if person is not None:
            self.person = person
        elif isinstance(gains, ReflexGains) or (gains is None and reflex):
            self.person = ReflexPerson(body.mass_kg, body.height_m, stride, self.tick_s, gains)
        else:
            # Subject N walks with its calibration where it has one (`sim.calibration`).
            self.person = TrackingPerson(
                body.mass_kg,
                body.thigh_length,
                body.shank_length,
                body.leg_length,
                stride,
                subject.adapt_strides,
                self.tick_s,
                gains if gains is not None else calibration.gains_for(subject.number),
                activation_s=self.config.activation_s,
                belt_gain=self.config.belt_gain,
                motor_noise=self.config.motor_noise,
                rng=np.random.default_rng([NOISE_STREAM, subject.number, self.config.noise_seed]),
            )
        # The device's controller sees the same force-plate events as the gait recorder.
        self.device = (
            Exoskeleton(self.model, self.data, exo, body.mass_kg) if exo is not None else None
        )
        self.fell = False
        self.diverged = False
        self.gait = GaitRecorder()
        self.metabolics = MetabolicModel(body.mass_kg, metabolic)
        self.metabolic_power_w = self.metabolics.standing_w
        self.person.attach(self.data.ctrl, self.model.actuator_biasprm)
        self.meter = JointMeter(self.model, self.data)
        self._start_pose()

    # -- state accessors ---------------------------------------------------------------------
    @property
    def time(self) -> float:
        return float(self.data.time)

    @property
    def tick_s(self) -> float:
        """Duration of one control tick, s."""
        return self.config.ticks * float(self.model.opt.timestep)

    @property
    def physics_steps(self) -> int:
        return round(self.data.time / self.model.opt.timestep)

    def joint_angles(self) -> np.ndarray:
        """Hip, knee, ankle of the right then left leg, rad."""
        return self.data.qpos[3:9].copy()

    def joint_velocities(self) -> np.ndarray:
        return self.data.qvel[3:9].copy()

    def joint_torques(self) -> np.ndarray:
        """The person's own joint torques (no device torque), N m, order of `joint_angles`."""
        return self.data.actuator_force[:6].copy()

    def vertical_grf(self) -> tuple[float, float]:
        """Vertical ground reaction force under (right, left) foot, N."""
        return self.plates.vertical(self.data)

    @property
    def events(self) -> list[GaitEvent]:
        return self.plates.events

    def exo_torque(self) -> tuple[float, float]:
        """Device torque at (right, left) ankle, N m, plantarflexion negative."""
        return self.device.torque if self.device is not None else (0.0, 0.0)

    def set_device(
        self,
        mode: DeviceMode,
        p: float | None = None,
        end: float | None = None,
        at_heel_strike: bool = False,
    ) -> None:
        """Run the worn device "unpowered" (150 kPa, never ON) or "powered" at onset `p`, its
        actuation ending at phase `end` or at toe off (None); taken at the next control tick,
        or, `at_heel_strike`, by each leg at its next heel strike (`Exoskeleton.set_mode`)."""
        if self.device is None:
            raise ConfigError("the walker wears no exoskeleton (built with exo=None)")
        self.device.set_mode(mode, p, end, at_heel_strike)

    # -- stepping ---------------------------------------------------------------------------
    def _start_pose(self) -> None:
        """Right heel strike, left leg at mid stride, moving at the target speed."""
        m, d = self.model, self.data
        person = self.person
        person.reset(0.0)
        lean = person.trunk_lean_rad
        d.qpos[2] = lean
        for i, s in enumerate((0.0, 0.5)):
            n = int(s * PHASE_BINS)
            d.qpos[3 + 3 * i] = reference.HIP.table(PHASE_BINS)[n] * DEG + lean
            d.qpos[4 + 3 * i] = reference.KNEE.table(PHASE_BINS)[n] * DEG
            d.qpos[5 + 3 * i] = reference.ANKLE.table(PHASE_BINS)[n] * DEG
        mujoco.mj_kinematics(m, d)
        lowest = min(d.geom_xpos[m.geom(f"{p}_{s}").id][2] for p in ("heel", "toe") for s in SIDES)
        d.qpos[1] -= lowest - m.geom_size[m.geom("heel_r").id][0] + 0.002
        d.qvel[0] = person.target_speed
        mujoco.mj_forward(m, d)

    def step(self, ticks: int = 1) -> None:
        """Advance `ticks` control ticks (each `config.substeps` physics steps)."""
        m, d = self.model, self.data
        person, plates, gait, metabolics = self.person, self.plates, self.gait, self.metabolics
        # MuJoCo's arrays, as views made once: each attribute read of MjData makes a new one.
        qpos, qvel = d.qpos, d.qvel
        substeps = self.config.ticks
        dt = self.tick_s
        device = self.device
        meter = self.meter
        exo = (0.0, 0.0)
        # root_z slides relative to the pelvis body's rest height.
        fall_z = (
            self.config.fall_height * self.subject.body.leg_length
            - m.body_pos[m.body("pelvis").id][2]
        )
        for _ in range(ticks):
            if self.fell:
                return
            events = plates.update(d)
            gait.events(events)
            if qpos[1] < fall_z:
                self.fell = True
                return
            time = float(d.time)
            if device is not None:
                device.events(events)
                device.update(time)
                exo = device.torque
            person.control(time, qpos, qvel, plates.forces, events, exo)
            stance = person.stance
            late = (
                stance["r"] and person.phase("r", time) >= LATE_STANCE,
                stance["l"] and person.phase("l", time) >= LATE_STANCE,
            )
            meter.advance(substeps)
            if d.time < time:
                # MuJoCo resets the state when it diverges (NaN, singular inertia): that is a
                # failed walk, never a fresh start.
                self.fell = True
                self.diverged = True
                return
            # Lists for the gait recorder's Python, arrays for the metabolic model's kernel.
            torques, powers = meter.means.tolist()
            gait.sample(dt, torques, powers, exo, late)
            self.metabolic_power_w = metabolics.sample(
                dt, meter.torques, meter.powers, person.fibre_power()
            )
