"""The seed's bilateral ankle exoskeleton as a physical actuator on the walker.

Per leg: a McKibben muscle (`sim.mckibben`) in series with an inextensible strap, pulling along
the MuJoCo tendon `exo_{side}` from the top-rear of the shank to the back of the heel (10.1 cm
behind the ankle axis, `sim.body.add_exoskeleton`), its pressure from a valve and tubing
(`sim.valve`), the valve driven by the seed's phase-threshold law (`sim.controller`).

Each control tick the muscle's tension is linearised about the tendon's length at the new
pressure, and MuJoCo's affine actuator (force = ctrl + bias * length, clamped to (-inf, 0] so it
only pulls) carries that line through the tick's physics steps: the muscle stays a stiff
length-dependent spring inside the integrator rather than a force held for a whole tick.

Modes: "unpowered" (worn, 150 kPa, valve never ON) and "powered" (valve ON from p <= S until the
leg's toe off, or until S reaches the actuation end if one is set). No device at all is
`Walker(exo=None)`.

Two sizing rules, both per subject and fixed when the walker is built (the defaults fit the
tracking person's gait; `sim.walker.WalkerConfig.fitted_exo` fits each person's):

* slack: the strap's length is set so that at the OFF pressure the muscle is just slack with the
  ankle at `slack_dorsiflexion_deg` (25 degrees), beyond the walker's largest dorsiflexion in
  steady gait (18-19.5 degrees, `sim.walker.DEVICE_FIT_DEG`), so a quiet device never brakes
  the swing or the stance (the start-up's first push-off can swing the ankle further: the
  device may pull then). At ON pressure the muscle is then taut only with the ankle
  dorsiflexed past about 0.8 degrees; a shorter strap (`WalkerConfig.fitted_exo`'s
  `slack_dorsiflexion_deg`) pulls further into the push-off and brakes the stance when OFF;
* force: the muscle's section is set so that at the ON pressure, with the ankle at
  `sizing_dorsiflexion_deg` (15 degrees, the walker's peak late-stance dorsiflexion unassisted
  when the device was sized; `sim.walker.DEVICE_FIT_DEG`), its torque is `assist_fraction`
  (0.5, the seed's "about 50%") of the body-mass rule `reference_moment_nm_per_kg` x body
  mass (1.6 N m/kg, the walker's unassisted peak biological ankle moment as `bilo walk`
  reports it).
"""

import math
from collections.abc import Iterable
from dataclasses import dataclass, field
from typing import Literal

import mujoco

from bilo.errors import ConfigError
from bilo.validation import check_range
from sim.body import SIDES
from sim.controller import Event, PhaseThresholdController
from sim.mckibben import McKibben
from sim.valve import PressureLine, ValveConfig

DeviceMode = Literal["unpowered", "powered"]


@dataclass(frozen=True)
class ExoConfig:
    """The device worn on both legs.

    Attributes:
        mass_kg: one leg's device with muscle and load cell (seed: 2.02 kg).
        cuff_share: the part of `mass_kg` on the shank (cuff, muscle, load cell); the rest is the
            heel plate on the foot (our assumption: the seed gives only the total).
        assist_fraction: torque at the sizing angle and ON pressure, as a fraction of the
            reference peak moment (30-50%: the seed's "about 50%", the gait controller's limit).
        reference_moment_nm_per_kg: the unassisted peak biological ankle moment per kilogram.
        sizing_dorsiflexion_deg: ankle angle at which the force rule holds.
        slack_dorsiflexion_deg: largest ankle angle at which the muscle is slack at OFF pressure.
        muscle_length_fraction: the muscle's rest length over the path's length at 0 degrees
            (the strap, load cell and anchors take the rest).
        braid_angle_deg, bladder_pa: of the muscle (`sim.mckibben.McKibben`).
        valve: the pneumatics.
    """

    mass_kg: float = 2.02
    cuff_share: float = 0.75
    assist_fraction: float = 0.5
    reference_moment_nm_per_kg: float = 1.6
    sizing_dorsiflexion_deg: float = 15.0
    slack_dorsiflexion_deg: float = 25.0
    muscle_length_fraction: float = 0.85
    braid_angle_deg: float = 20.0
    bladder_pa: float = 8.0e6
    valve: ValveConfig = field(default_factory=ValveConfig)

    def __post_init__(self) -> None:
        check_range("mass_kg", self.mass_kg, 0.0, 10.0)
        check_range("cuff_share", self.cuff_share, 0.0, 1.0)
        check_range("assist_fraction", self.assist_fraction, 0.0, 1.0, low_open=True)
        check_range("reference_moment_nm_per_kg", self.reference_moment_nm_per_kg, 0.5, 3.0)
        check_range("sizing_dorsiflexion_deg", self.sizing_dorsiflexion_deg, -20.0, 25.0)
        check_range("slack_dorsiflexion_deg", self.slack_dorsiflexion_deg, 0.0, 30.0)
        check_range("muscle_length_fraction", self.muscle_length_fraction, 0.3, 0.9)


class Exoskeleton:
    """Both legs' devices on a compiled walker model that has `add_exoskeleton`'s elements."""

    def __init__(
        self, model: mujoco.MjModel, data: mujoco.MjData, config: ExoConfig, body_mass_kg: float
    ) -> None:
        self.config = config
        self.controller = PhaseThresholdController(1.0)
        self.mode: DeviceMode = "unpowered"
        self.lines = [PressureLine(config.valve) for _ in SIDES]
        self.valves_on = (False, False)
        self._model = model
        self._actuators = [model.actuator(f"exo_{side}").id for side in SIDES]
        self._tendons = [model.tendon(f"exo_{side}").id for side in SIDES]
        # Where d(length)/d(ankle angle) sits in MuJoCo's sparse tendon Jacobian.
        self._arm_index = []
        for tendon, side in zip(self._tendons, SIDES, strict=True):
            start = int(model.ten_J_rowadr[tendon])
            columns = model.ten_J_colind[start : start + int(model.ten_J_rownnz[tendon])]
            dof = int(model.joint(f"ankle_{side}").dofadr[0])
            self._arm_index.append(start + list(columns).index(dof))
        # Views into the walker's model and data, taken once: fetching them costs more than the
        # muscle's arithmetic, every control tick.
        self._force = data.actuator_force
        self._ctrl = data.ctrl
        self._lengths = data.ten_length
        self._jacobian = data.ten_J
        self._bias = model.actuator_biasprm

        valve = config.valve
        rest = config.muscle_length_fraction * self.path_length(0.0)[0]
        # The force per unit section, and so the free lengths, do not depend on the radius: size
        # the strap with any, then the radius from the force rule.
        shape = McKibben(rest, 0.01, config.braid_angle_deg, config.bladder_pa)
        slack_path, _ = self.path_length(config.slack_dorsiflexion_deg)
        # Strap length: at OFF pressure the muscle reaches its free length exactly at the slack
        # angle, so it is slack at every smaller angle.
        self.strap_m = slack_path - rest * (1.0 - shape.free_contraction(valve.off_pa))
        sizing_path, arm = self.path_length(config.sizing_dorsiflexion_deg)
        per_area = shape.force(valve.on_pa, self.contraction(sizing_path, rest)) / shape.area_m2
        target_nm = config.assist_fraction * config.reference_moment_nm_per_kg * body_mass_kg
        if per_area <= 0.0:
            raise ConfigError(
                "the exoskeleton's muscle is slack at its sizing angle at ON pressure "
                f"(sizing_dorsiflexion_deg {config.sizing_dorsiflexion_deg} too far below "
                f"slack_dorsiflexion_deg {config.slack_dorsiflexion_deg})"
            )
        radius = math.sqrt(target_nm / (arm * per_area) / math.pi)
        self.muscle = McKibben(rest, radius, config.braid_angle_deg, config.bladder_pa)
        # The braid cannot lengthen past its rest length: the tension at full pressure there is
        # the most the muscle gives.
        cap = self.muscle.force(valve.on_pa, 0.0)
        for actuator in self._actuators:
            model.actuator_forcerange[actuator] = (-cap, 0.0)

    def path_length(self, ankle_deg: float) -> tuple[float, float]:
        """The tendon path's length (m) and moment arm (m) with the ankle at `ankle_deg`."""
        data = mujoco.MjData(self._model)
        data.qpos[self._model.joint("ankle_r").qposadr[0]] = math.radians(ankle_deg)
        mujoco.mj_fwdPosition(self._model, data)
        return float(data.ten_length[self._tendons[0]]), float(data.ten_J[self._arm_index[0]])

    def contraction(self, path_m: float, rest_m: float | None = None) -> float:
        """The muscle's contraction when the strap is taut over a path of `path_m`."""
        rest = self.muscle.rest_length_m if rest_m is None else rest_m
        return 1.0 - (path_m - self.strap_m) / rest

    def set_mode(
        self,
        mode: DeviceMode,
        p: float | None = None,
        end: float | None = None,
        at_heel_strike: bool = False,
    ) -> None:
        """Switch to "unpowered" (p must be None) or "powered" at onset `p`, ending at `end`
        (None: at toe off). The onset and end apply at once, or `at_heel_strike`, to each leg
        from its next heel strike (`PhaseThresholdController.schedule`; a device switched on
        from unpowered actuates no leg before then). Unpowered applies at once."""
        if mode not in ("unpowered", "powered"):
            raise ConfigError(f"device mode must be unpowered or powered (got {mode!r})")
        if (mode == "powered") != (p is not None):
            raise ConfigError("p is given exactly when the device is powered")
        if p is None and end is not None:
            raise ConfigError("an actuation end needs a powered device")
        if p is not None and at_heel_strike:
            self.controller.schedule(p, end, from_idle=self.mode != "powered")
        elif p is not None:
            self.controller.p = p
            self.controller.end = end
        self.mode = mode

    def events(self, events: Iterable[Event]) -> None:
        self.controller.events(events)

    @property
    def torque(self) -> tuple[float, float]:
        """Torque (right, left) about the ankles at the last physics step, N m, plantarflexion
        negative (what the load cell and moment arm give)."""
        force, jacobian, arm, actuators = (
            self._force,
            self._jacobian,
            self._arm_index,
            self._actuators,
        )
        return (
            float(force[actuators[0]] * jacobian[arm[0]]),
            float(force[actuators[1]] * jacobian[arm[1]]),
        )

    def tension(self) -> tuple[float, float]:
        """Muscle tension (right, left) at the last physics step, N."""
        force = self._force
        return -float(force[self._actuators[0]]), -float(force[self._actuators[1]])

    def update(self, time: float) -> None:
        """One control tick at `time`: valve commands, pressures, and the muscles' force lines."""
        on = self.controller.valves(time) if self.mode == "powered" else (False, False)
        self.valves_on = on
        muscle, lines = self.muscle, self.lines
        rest, strap = muscle.rest_length_m, self.strap_m
        lengths, ctrl, bias = self._lengths, self._ctrl, self._bias
        for i in range(2):
            actuator, tendon = self._actuators[i], self._tendons[i]
            line = lines[i]
            line.command(time, on[i])
            # ten_length is from the last step's forward pass, one physics step old: close
            # enough for the point the line is drawn through.
            length = float(lengths[tendon])
            tension, stiffness = muscle.force_and_stiffness(
                line.advance(time), 1.0 - (length - strap) / rest
            )
            slope = stiffness / rest
            ctrl[actuator] = slope * length - tension
            bias[actuator, 1] = -slope
