"""Rerun recordings of the walker: its bodies, the force plates, the device and the metabolics.

Entities, on the timeline ``session_time`` of `bilo.rerun_log` (so a run's breaths and the
walker that made them line up):

    ``walker/geoms/<geom>``       the model's capsules and spheres, posed at ``body_hz``
    ``walker/floor``              the ground
    ``gait/grf/<leg>``            vertical ground reaction force per foot (N)
    ``gait/events``               heel strikes and toe offs from the force plates (text)
    ``leg/<leg>/phase_S``         the controller's phase S (empty before its first stride time)
    ``leg/r/p``                   the onset in effect (both legs share it)
    ``leg/<leg>/S_TO``            S at that leg's last toe off
    ``leg/<leg>/valve``           the valve command (0 or 1)
    ``leg/<leg>/pressure_kpa``    the muscle's pressure
    ``leg/<leg>/exo_torque_nm``   the device's ankle torque (plantarflexion negative)
    ``leg/<leg>/ankle_moment_nm`` the person's own ankle moment
    ``leg/<leg>/ankle_power_w``   the person's ankle power
    ``metabolics/instantaneous_w_per_kg``  the metabolic model's gross power

Scalars are sampled every control tick and sent in batches with `send_columns`; body poses at
``body_hz`` (60 Hz by default), which is what a viewer needs and a fraction of the physics rate.
"""

from typing import Any

import mujoco
import numpy as np
from scipy.spatial.transform import Rotation

from bilo.rerun_log import TIMELINE
from bilo.validation import check_range
from sim.body import SIDES
from sim.walker import Walker

_FLUSH_TICKS = 5000
_NAN = float("nan")
# The scalar entities in the order of a sampled row (after its time).
_SCALARS = (
    "gait/grf/r",
    "gait/grf/l",
    "leg/r/phase_S",
    "leg/l/phase_S",
    "leg/r/p",
    "leg/r/S_TO",
    "leg/l/S_TO",
    "leg/r/valve",
    "leg/l/valve",
    "leg/r/pressure_kpa",
    "leg/l/pressure_kpa",
    "leg/r/exo_torque_nm",
    "leg/l/exo_torque_nm",
    "leg/r/ankle_moment_nm",
    "leg/l/ankle_moment_nm",
    "leg/r/ankle_power_w",
    "leg/l/ankle_power_w",
    "metabolics/instantaneous_w_per_kg",
)


class WalkRecorder:
    """Samples a walker into a rerun stream: `follow` a walker, then `tick` after every tick.

    Args:
        stream: an open recording stream (`bilo.rerun_log.open_stream`).
        model: the walker's model (its geoms are logged once, as static shapes).
        body_hz: how often the bodies' poses are logged.
    """

    def __init__(self, stream: Any, model: mujoco.MjModel, body_hz: float = 60.0) -> None:
        self.stream = stream
        self.model = model
        self.walker: Walker | None = None
        self.offset_s = 0.0
        self._body_dt = 1.0 / check_range("body_hz", body_hz, 1.0, 1000.0)
        self._next_pose = -np.inf
        self._events_seen = 0
        self._rows: list[tuple[float, ...]] = []
        self._poses: tuple[list[float], list[np.ndarray], list[np.ndarray]] = ([], [], [])
        self._texts: tuple[list[float], list[str]] = ([], [])
        self._toe_off_phase = dict.fromkeys(SIDES, _NAN)
        shown = (int(mujoco.mjtGeom.mjGEOM_CAPSULE), int(mujoco.mjtGeom.mjGEOM_SPHERE))
        self._geoms = [g for g in range(model.ngeom) if model.geom_type[g] in shown]
        self._names = [
            mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_GEOM, g) or str(g) for g in self._geoms
        ]
        # The person's ankle actuators and the ankle joints' velocity indices, right then left.
        self._ankle_actuators = tuple(model.actuator(f"ankle_{side}").id for side in SIDES)
        self._ankle_dofs = tuple(int(model.joint(f"ankle_{side}").dofadr[0]) for side in SIDES)
        self._per_kg = 0.0
        self._static()

    def follow(self, walker: Walker, session_minus_walker_s: float = 0.0) -> None:
        """Record `walker` from now on, its time shifted by the given offset onto the timeline."""
        if walker is not self.walker:
            self.walker = walker
            self._events_seen = len(walker.events)
            self._next_pose = -np.inf
            self._per_kg = 1.0 / walker.subject.body.mass_kg
        self.offset_s = session_minus_walker_s

    def _static(self) -> None:
        import rerun as rr

        m = self.model
        for g, geom in zip(self._geoms, self._names, strict=True):
            name = f"walker/geoms/{geom}"
            radius = float(m.geom_size[g][0])
            color = (m.geom_rgba[g] * 255).astype(np.uint8)
            if m.geom_type[g] == int(mujoco.mjtGeom.mjGEOM_CAPSULE):
                half = float(m.geom_size[g][1])
                # Rerun's capsule starts at its origin and runs along +z; MuJoCo's is centred.
                shape = rr.Capsules3D(
                    lengths=[2 * half], radii=[radius], translations=[[0, 0, -half]], colors=[color]
                )
            else:
                shape = rr.Ellipsoids3D(
                    half_sizes=[[radius] * 3], colors=[color], fill_mode="solid"
                )
            self.stream.log(name, shape, static=True)
        self.stream.log(
            "walker/floor",
            rr.Boxes3D(
                centers=[[0, 0, -0.005]], half_sizes=[[200, 1, 0.005]], colors=[[90, 90, 90]]
            ),
            static=True,
        )
        for side in SIDES:
            self.stream.log(f"leg/{side}/valve", rr.SeriesLines(names=f"valve {side}"), static=True)

    def tick(self) -> None:
        """Sample the followed walker's present state."""
        w = self.walker
        if w is None:
            raise RuntimeError("WalkRecorder.tick before follow")
        d = w.data
        time = float(d.time)
        device = w.device
        force, velocity = d.actuator_force, d.qvel
        (act_r, act_l), (dof_r, dof_l) = self._ankle_actuators, self._ankle_dofs
        grf = w.vertical_grf()
        exo = w.exo_torque()
        if device is None:
            phase_r = phase_l = pressure_r = pressure_l = p = _NAN
            valve_r = valve_l = False
        else:
            controller = device.controller
            phase_r = _or_nan(controller.phase("r", time))
            phase_l = _or_nan(controller.phase("l", time))
            valve_r, valve_l = device.valves_on
            pressure_r, pressure_l = (line.pressure / 1000.0 for line in device.lines)
            p = controller.p if device.mode == "powered" else _NAN
        self._rows.append(
            (
                time + self.offset_s,
                grf[0],
                grf[1],
                phase_r,
                phase_l,
                p,
                self._toe_off_phase["r"],
                self._toe_off_phase["l"],
                float(valve_r),
                float(valve_l),
                pressure_r,
                pressure_l,
                exo[0],
                exo[1],
                force[act_r],
                force[act_l],
                force[act_r] * velocity[dof_r],
                force[act_l] * velocity[dof_l],
                w.metabolic_power_w * self._per_kg,
            )
        )
        events = w.events
        if len(events) > self._events_seen:
            for event in events[self._events_seen :]:
                self._texts[0].append(event.time + self.offset_s)
                self._texts[1].append(f"{event.kind.replace('_', ' ')} {event.side}")
                if event.kind == "toe_off" and device is not None:
                    phase = device.controller.phase(event.side, event.time)
                    self._toe_off_phase[event.side] = _or_nan(phase)
            self._events_seen = len(events)
        if time >= self._next_pose:
            self._next_pose = max(self._next_pose + self._body_dt, time)
            self._poses[0].append(time + self.offset_s)
            self._poses[1].append(d.geom_xpos[self._geoms].copy())
            self._poses[2].append(d.geom_xmat[self._geoms].copy())
        if len(self._rows) >= _FLUSH_TICKS:
            self.flush()

    def flush(self) -> None:
        import rerun as rr

        if self._rows:
            table = np.asarray(self._rows, dtype=float)
            self._rows = []
            for column, entity in enumerate(_SCALARS, start=1):
                keep = np.isfinite(table[:, column])
                if keep.any():
                    self.stream.send_columns(
                        entity,
                        indexes=[rr.TimeColumn(TIMELINE, duration=table[keep, 0])],
                        columns=rr.Scalars.columns(scalars=table[keep, column]),
                    )
        if self._texts[0]:
            self.stream.send_columns(
                "gait/events",
                indexes=[rr.TimeColumn(TIMELINE, duration=np.asarray(self._texts[0]))],
                columns=rr.TextLog.columns(text=self._texts[1]),
            )
            self._texts = ([], [])
        times, positions, matrices = self._poses
        if times:
            index = [rr.TimeColumn(TIMELINE, duration=np.asarray(times))]
            pos = np.asarray(positions)
            # Rotation gives rerun's (x, y, z, w) order.
            quat = Rotation.from_matrix(np.asarray(matrices).reshape(-1, 3, 3)).as_quat()
            quat = quat.reshape(len(times), len(self._geoms), 4)
            for i, name in enumerate(self._names):
                self.stream.send_columns(
                    f"walker/geoms/{name}",
                    indexes=index,
                    columns=rr.Transform3D.columns(translation=pos[:, i], quaternion=quat[:, i]),
                )
            self._poses = ([], [], [])


def _or_nan(value: float | None) -> float:
    return _NAN if value is None else value
