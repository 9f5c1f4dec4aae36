"""The simulated subject walking: body, force plates, person and (optionally) ankle assistance.

`Walker` steps physics in blocks of `substeps` MuJoCo steps per control tick; the person's PD law
runs inside every physics step (affine actuator bias) while its targets and feedforward change at
the control rate, like a nervous system that updates commands far more slowly than muscles
respond. Walking is on level ground with the speed regulated to 1.2 m/s by the person.
"""

import math
from collections import deque
from dataclasses import dataclass

import mujoco
import numpy as np

from bilo.validation import check_int, check_range
from sim import reference
from sim.body import SIDES, build_model
from sim.controller import PhaseThresholdController
from sim.forceplate import DetectorConfig, ForcePlates, GaitEvent
from sim.gait import GaitRecorder
from sim.metabolics import MetabolicConfig, MetabolicModel
from sim.person import DEG, PHASE_BINS, Person, TrackingGains, TrackingPerson
from sim.subjects import Subject

# Preferred stride time at 1.2 m/s for the nominal subject (Winter 1991: natural cadence about
# 105 steps/min), scaled with the square root of leg length (dynamic similarity, Alexander 1984).
NOMINAL_STRIDE_S = 1.10
NOMINAL_LEG_M = 0.530 * 1.794
# Late stance, for the share of positive joint work: from 40% of the stride to toe off.
LATE_STANCE = 0.4


@dataclass(frozen=True)
class WalkerConfig:
    """How the walker is run.

    Attributes:
        substeps: physics steps per control tick (physics runs at the model's 1 ms).
        fall_height: the hip falling below this fraction of the leg length is a fall.
    """

    substeps: int = 4
    fall_height: float = 0.7

    def __post_init__(self) -> None:
        check_int("substeps", self.substeps, 1, 20)
        check_range("fall_height", self.fall_height, 0.3, 0.95)


@dataclass(frozen=True)
class AnkleAssist:
    """An ideal ankle torque source on the seed's timing law (until the exoskeleton of issue 4).

    ON from p <= S until the leg's toe off (S_TO in the seed's law is the force plates' toe-off
    event), S = time since this leg's heel strike over the 5-stride moving average of stride
    time, both from the force plates. The command reaches the ankle after the
    seed's 28 ms electromechanical delay and rises and falls with a first-order lag (`lag_s`,
    our stand-in for the pneumatic muscle's pressure dynamics until issue 4 models them).

    Attributes:
        p: actuation onset (normalised stride time).
        peak_nm: plantarflexion torque while ON, N m (positive number).
        delay_s: electromechanical delay (seed: 28 ms).
        lag_s: time constant of the torque's rise and fall.
    """

    p: float
    peak_nm: float
    delay_s: float = 0.028
    lag_s: float = 0.05

    def __post_init__(self) -> None:
        check_range("p", self.p, 0.0, 1.0)
        check_range("peak_nm", self.peak_nm, 0.0, 300.0)
        check_range("delay_s", self.delay_s, 0.0, 0.2)
        check_range("lag_s", self.lag_s, 0.0, 0.5)


class Walker:
    """One subject walking; see the module docstring."""

    def __init__(
        self,
        subject: Subject,
        config: WalkerConfig | None = None,
        gains: TrackingGains | None = None,
        assist: AnkleAssist | None = None,
        detector: DetectorConfig | None = None,
        metabolic: MetabolicConfig | None = None,
        person: Person | None = None,
    ) -> None:
        self.subject = subject
        self.config = config or WalkerConfig()
        self.model = build_model(subject.body)
        self.data = mujoco.MjData(self.model)
        self.plates = ForcePlates(self.model, detector)
        body = subject.body
        stride = NOMINAL_STRIDE_S * math.sqrt(body.leg_length / NOMINAL_LEG_M)
        # `person` replaces the default tracking controller (any `Person`); `gains` tune the
        # default one.
        self.person: Person = person or TrackingPerson(
            body.mass_kg,
            body.thigh_length,
            body.shank_length,
            body.leg_length,
            stride,
            subject.adapt_strides,
            gains,
        )
        self.assist = assist
        self._ankle_dofs = [self.model.joint(f"ankle_{s}").dofadr[0] for s in SIDES]
        # The device's controller sees the same force-plate events as the gait recorder; its
        # valve commands reach the ankle `delay_s` later (the electromechanical delay).
        self.controller = PhaseThresholdController(assist.p if assist else 1.0)
        self._commands: deque[tuple[float, tuple[bool, bool]]] = deque()
        self._exo = [0.0, 0.0]
        self.fell = False
        self.diverged = False
        self.gait = GaitRecorder()
        self.metabolics = MetabolicModel(body.mass_kg, metabolic)
        self.metabolic_power_w = self.metabolics.standing_w
        self._start_pose()

    # -- state accessors ---------------------------------------------------------------------
    @property
    def time(self) -> float:
        return float(self.data.time)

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
        return self._exo[0], self._exo[1]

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
        self.start_qpos = d.qpos.copy()
        self.start_qvel = d.qvel.copy()

    def step(self, ticks: int = 1) -> None:
        """Advance `ticks` control ticks (each `config.substeps` physics steps)."""
        m, d = self.model, self.data
        person, plates = self.person, self.plates
        bias = m.actuator_biasprm
        substeps = self.config.substeps
        # root_z slides relative to the pelvis body's rest height.
        fall_z = (
            self.config.fall_height * self.subject.body.leg_length
            - m.body_pos[m.body("pelvis").id][2]
        )
        for _ in range(ticks):
            if self.fell:
                return
            events = plates.update(d)
            self.controller.events(events)
            self.gait.events(events)
            grf = plates.vertical(d)
            qpos = d.qpos.tolist()
            if qpos[1] < fall_z:
                self.fell = True
                return
            time = float(d.time)
            qvel = d.qvel.tolist()
            self._apply_assist(time)
            person.control(time, qpos, qvel, grf, events, (self._exo[0], self._exo[1]))
            ctrl, kp, kd = person.commands
            d.ctrl[:6] = ctrl
            bias[:6, 1] = kp
            bias[:6, 2] = kd
            torques = d.actuator_force[:6].tolist()
            velocities = qvel[3:9]
            late = (
                person.stance["r"] and person.phase("r", time) >= LATE_STANCE,
                person.stance["l"] and person.phase("l", time) >= LATE_STANCE,
            )
            dt = substeps * m.opt.timestep
            self.gait.sample(dt, torques, velocities, (self._exo[0], self._exo[1]), late)
            self.metabolic_power_w = self.metabolics.sample(dt, torques, velocities)
            mujoco.mj_step(m, d, nstep=substeps)
            if d.time < time:
                # MuJoCo resets the state when it diverges (NaN, singular inertia): that is a
                # failed walk, never a fresh start.
                self.fell = True
                self.diverged = True
                return

    def _apply_assist(self, time: float) -> None:
        assist = self.assist
        if assist is None:
            return
        dt = self.config.substeps * self.model.opt.timestep
        follow = min(1.0, dt / assist.lag_s) if assist.lag_s > 0 else 1.0
        if assist.p != self.controller.p:  # a new onset applies from this control tick
            self.controller.p = assist.p
        self._commands.append((time, self.controller.valves(time)))
        while len(self._commands) > 1 and self._commands[1][0] <= time - assist.delay_s:
            self._commands.popleft()
        sent_at, valves = self._commands[0]
        delayed = valves if sent_at <= time - assist.delay_s else (False, False)
        for i, on in enumerate(delayed):
            target = -assist.peak_nm if on else 0.0
            self._exo[i] += follow * (target - self._exo[i])
            self.data.qfrc_applied[self._ankle_dofs[i]] = self._exo[i]
