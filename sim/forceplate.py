"""The instrumented split-belt treadmill: vertical ground reaction force per foot and gait events.

The forces come from MuJoCo `contact` sensors (net contact force between each foot and the floor,
summed inside `mj_step`); events are detected from them the way a force-plate system does, with a
load threshold, hysteresis and a debounce time, not from the simulator's contact list. The event
time is the threshold crossing; the event becomes known `debounce_s` later, which is the latency
an online device controller sees.
"""

from dataclasses import dataclass
from typing import Literal

import mujoco
import numpy as np

from bilo.validation import check_range
from sim.body import SIDES

EventKind = Literal["heel_strike", "toe_off"]


@dataclass(frozen=True)
class GaitEvent:
    """A heel strike or toe off of one leg at `time` (s, the threshold crossing)."""

    time: float
    side: str
    kind: EventKind


@dataclass(frozen=True)
class DetectorConfig:
    """Thresholds of the event detector.

    Attributes:
        on_n: load above which a foot counts as loaded (N). Commercial treadmills use 20-50 N
            (e.g. Zeni, Richards and Higginson 2008, Gait Posture 27:710-714, use 20 N).
        off_n: load below which a loaded foot counts as unloaded (N); below `on_n` for hysteresis.
        debounce_s: how long a crossing must persist before it is accepted (s).
    """

    on_n: float = 30.0
    off_n: float = 20.0
    debounce_s: float = 0.010

    def __post_init__(self) -> None:
        check_range("on_n", self.on_n, 0.0, 500.0, low_open=True)
        check_range("off_n", self.off_n, 0.0, self.on_n, low_open=True)
        check_range("debounce_s", self.debounce_s, 0.0, 0.1)


@dataclass(slots=True)
class _FootState:
    side: str
    loaded: bool = False
    pending_since: float | None = None


class ForcePlates:
    """Reads each foot's vertical ground reaction force and turns it into gait events."""

    def __init__(self, model: mujoco.MjModel, config: DetectorConfig | None = None) -> None:
        self.config = config or DetectorConfig()
        # The sensor reports the force that the foot exerts on the floor, so the reaction on the
        # foot is its negative; z is the third component (reduce="netforce" is in world axes).
        self._z_right, self._z_left = (
            int(model.sensor_adr[model.sensor(f"grf_{side}").id]) + 2 for side in SIDES
        )
        self._feet = {side: _FootState(side) for side in SIDES}
        self._right, self._left = (self._feet[side] for side in SIDES)
        self.events: list[GaitEvent] = []
        # The forces of the last `update`, (right, left) N.
        self.forces = (0.0, 0.0)
        self._floor = model.geom("floor").id
        self._foot_bodies = np.array([model.body(f"foot_{side}").id for side in SIDES])

    def vertical(self, data: mujoco.MjData) -> tuple[float, float]:
        """Vertical ground reaction force on (right, left) foot, N (>= 0)."""
        sensors = data.sensordata
        return -float(sensors[self._z_right]), -float(sensors[self._z_left])

    def update(self, data: mujoco.MjData) -> list[GaitEvent]:
        """Process one sample at `data.time`; return the events accepted at this sample.

        The sample's forces are kept in `forces`.
        """
        self.forces = right, left = self.vertical(data)
        config = self.config
        new: list[GaitEvent] = []
        for foot, force in ((self._right, right), (self._left, left)):
            if not (force < config.off_n if foot.loaded else force > config.on_n):
                foot.pending_since = None
                continue
            time = float(data.time)
            if foot.pending_since is None:
                foot.pending_since = time
            if time - foot.pending_since >= config.debounce_s - 1e-9:
                kind: EventKind = "toe_off" if foot.loaded else "heel_strike"
                new.append(GaitEvent(foot.pending_since, foot.side, kind))
                foot.loaded = not foot.loaded
                foot.pending_since = None
        if new:
            self.events.extend(new)
        return new

    def loaded(self, side: str) -> bool:
        """Whether the detector currently counts `side` as on the ground."""
        return self._feet[side].loaded

    def true_contact(
        self, model: mujoco.MjModel, data: mujoco.MjData, floor_n: float = 1.0
    ) -> np.ndarray:
        """The simulator's own view: does each foot press on the floor now? (For tests.)

        A foot counts as touching when its contacts carry more than `floor_n` newtons of normal
        force: MuJoCo's soft contacts exist a fraction of a millimetre before they carry load, and
        a toe trailing off the floor at zero force is not a contact any instrument could see.
        """
        normal = np.zeros(len(SIDES))
        wrench = np.zeros(6)
        for i in range(data.ncon):
            g1, g2 = data.contact.geom[i]
            other = g2 if g1 == self._floor else g1 if g2 == self._floor else -1
            if other < 0:
                continue
            mujoco.mj_contactForce(model, data, i, wrench)
            normal[self._foot_bodies == model.geom_bodyid[other]] += wrench[0]
        return normal > floor_n
