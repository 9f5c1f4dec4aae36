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

Scalars are sampled at ``scalar_hz`` (62.5 Hz by default: every second 8 ms control tick of the
tracking person; 125 Hz is its every tick, the reflex person ticks every 4 ms), body poses at
``body_hz`` (60 Hz by default, at the scalar samples when they are as frequent), which is what a
viewer needs and a fraction of the physics rate. Between samples the walker steps in one call
(each interruption of the physics costs, more than the sample itself), samples go into flat
buffers, and they are sent in batches with `send_columns` (the overhead measured is in the
README's "Rerun recordings").
"""

import math
import struct
from typing import Any

import mujoco
import numpy as np

from bilo.rerun_log import TIMELINE
from bilo.validation import check_range
from sim.body import SIDES
from sim.exo import Exoskeleton
from sim.forceplate import GaitEvent
from sim.walker import Walker

# Samples held before a batch goes out (160 s of walking at 125 Hz, 15 MB of buffers): each
# send_columns call has a fixed cost, and sending costs a third less than in batches of 5000.
_FLUSH_SAMPLES = 20000
_NAN = float("nan")
# A sample is due this close to its time, in ticks (the walker's time is a sum of floats).
_SLACK_TICKS = 1e-6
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
_COLUMNS = 1 + len(_SCALARS)
_ROW = struct.Struct(f"{_COLUMNS}d")


class WalkRecorder:
    """Samples a walker into a rerun stream: `follow` a walker, then `walk` it.

    Args:
        stream: an open recording stream (`bilo.rerun_log.open_stream`).
        model: the walker's model (its geoms are logged once, as static shapes).
        body_hz: how often the bodies' poses are logged.
        scalar_hz: how often the scalars are logged (at most every control tick).
    """

    def __init__(
        self,
        stream: Any,
        model: mujoco.MjModel,
        body_hz: float = 60.0,
        scalar_hz: float = 62.5,
    ) -> None:
        self.stream = stream
        self.model = model
        self.walker: Walker | None = None
        self.offset_s = 0.0
        self._body_dt = 1.0 / check_range("body_hz", body_hz, 1.0, 1000.0)
        # A toe off's S is read from the controller at the next sample, which must come before
        # that leg's next heel strike: 10 Hz leaves a whole swing phase to spare.
        self._scalar_dt = 1.0 / check_range("scalar_hz", scalar_hz, 10.0, 1000.0)
        # Poses at scalar samples where those are as frequent: every stop of the walker costs.
        self._poses_at_samples = self._body_dt >= self._scalar_dt
        self._tick_s = self._slack_s = 1.0
        self._next_scalar = self._next_pose = 0.0
        self._events_seen = 0
        # Samples go into preallocated buffers (a row copy each), sent when full or flushed.
        self._rows = 0
        self._table = np.empty((_FLUSH_SAMPLES, _COLUMNS))
        self._poses = 0
        self._pose_times = np.empty(_FLUSH_SAMPLES)
        self._xpos = np.empty((_FLUSH_SAMPLES, model.ngeom, 3))
        self._xquat = np.empty((_FLUSH_SAMPLES, model.nbody, 4))
        self._texts: tuple[list[float], list[str]] = ([], [])
        self._toe_off_phase = dict.fromkeys(SIDES, _NAN)
        shown = (int(mujoco.mjtGeom.mjGEOM_CAPSULE), int(mujoco.mjtGeom.mjGEOM_SPHERE))
        self._geoms = [g for g in range(model.ngeom) if model.geom_type[g] in shown]
        self._names = [
            mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_GEOM, g) or str(g) for g in self._geoms
        ]
        # A geom's world orientation is its body's times its own: a linear map of the body's.
        self._geom_bodies = model.geom_bodyid[self._geoms].tolist()
        self._geom_maps = [_right_product(q) for q in model.geom_quat[self._geoms]]
        # The person's ankle actuators and the ankle joints' velocity indices, right then left.
        self._ankles = (
            *(model.actuator(f"ankle_{side}").id for side in SIDES),
            *(int(model.joint(f"ankle_{side}").dofadr[0]) for side in SIDES),
        )
        self._per_kg = 0.0
        self._static()

    def follow(self, walker: Walker, session_minus_walker_s: float = 0.0) -> None:
        """Record `walker` from now on, its time shifted by the given offset onto the timeline."""
        if walker is not self.walker:
            self.walker = walker
            self._events_seen = len(walker.events)
            self._tick_s = walker.tick_s
            self._slack_s = _SLACK_TICKS * self._tick_s
            # The first samples come after the first tick, and the rest evenly after them.
            self._next_scalar = self._next_pose = walker.time + self._tick_s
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

    def walk(self, ticks: int) -> None:
        """Step the followed walker `ticks` control ticks (until it falls), sampling on the way.

        The walker steps in one call up to the next sample due: a call per tick costs.
        """
        w = self.walker
        if w is None:
            raise RuntimeError("WalkRecorder.walk before follow")
        tick_s = self._tick_s
        while ticks > 0 and not w.fell:
            due = self._next_scalar
            if not self._poses_at_samples:
                due = min(due, self._next_pose)
            ahead = (due - w.time) / tick_s
            chunk = min(ticks, max(1, math.ceil(ahead - _SLACK_TICKS)))
            w.step(chunk)
            ticks -= chunk
            self._sample(w)

    def _sample(self, w: Walker) -> None:
        d = w.data
        time = d.time
        device = w.device
        events = w.events
        if len(events) > self._events_seen:
            self._events(events, device)
        sampled = time >= self._next_scalar - self._slack_s
        if sampled:
            self._next_scalar = max(self._next_scalar + self._scalar_dt, time)
            self._sample_scalars(w, d, time, device)
        if (sampled or not self._poses_at_samples) and time >= self._next_pose - self._slack_s:
            self._next_pose = max(self._next_pose + self._body_dt, time)
            n = self._poses
            self._pose_times[n] = time + self.offset_s
            # Whole arrays (a cheap copy); the shown geoms are picked out when sent.
            self._xpos[n] = d.geom_xpos
            self._xquat[n] = d.xquat
            self._poses = n + 1
        if self._rows == _FLUSH_SAMPLES or self._poses == _FLUSH_SAMPLES:
            self.flush()

    def _events(self, events: list[GaitEvent], device: Exoskeleton | None) -> None:
        for event in events[self._events_seen :]:
            self._texts[0].append(event.time + self.offset_s)
            self._texts[1].append(f"{event.kind.replace('_', ' ')} {event.side}")
            if event.kind == "toe_off" and device is not None:
                phase = device.controller.phase(event.side, event.time)
                self._toe_off_phase[event.side] = _NAN if phase is None else phase
        self._events_seen = len(events)

    def _sample_scalars(
        self, w: Walker, d: mujoco.MjData, time: float, device: Exoskeleton | None
    ) -> None:
        force = d.actuator_force.tolist()
        velocity = d.qvel.tolist()
        act_r, act_l, dof_r, dof_l = self._ankles
        grf_r, grf_l = w.vertical_grf()
        exo_r, exo_l = w.exo_torque()
        if device is None:
            phase_r = phase_l = pressure_r = pressure_l = p = _NAN
            valve_r = valve_l = False
        else:
            controller = device.controller
            s_r = controller.phase("r", time)
            s_l = controller.phase("l", time)
            phase_r = _NAN if s_r is None else s_r
            phase_l = _NAN if s_l is None else s_l
            valve_r, valve_l = device.valves_on
            line_r, line_l = device.lines
            pressure_r, pressure_l = line_r.pressure / 1000.0, line_l.pressure / 1000.0
            p = controller.p if device.mode == "powered" else _NAN
        moment_r, moment_l = force[act_r], force[act_l]
        s_to = self._toe_off_phase
        # struct writes the row straight into the buffer, at half the cost of a numpy row.
        _ROW.pack_into(
            self._table,
            self._rows * _ROW.size,
            time + self.offset_s,
            grf_r,
            grf_l,
            phase_r,
            phase_l,
            p,
            s_to["r"],
            s_to["l"],
            valve_r,
            valve_l,
            pressure_r,
            pressure_l,
            exo_r,
            exo_l,
            moment_r,
            moment_l,
            moment_r * velocity[dof_r],
            moment_l * velocity[dof_l],
            w.metabolic_power_w * self._per_kg,
        )
        self._rows += 1

    def flush(self) -> None:
        """Send what has been sampled so far."""
        import rerun as rr

        if self._rows:
            # A fresh copy, a column per row: what is sent never shares the buffer reused next.
            columns = self._table[: self._rows].T.copy()
            self._rows = 0
            times = columns[0]
            every = [rr.TimeColumn(TIMELINE, duration=times)]
            for values, entity in zip(columns[1:], _SCALARS, strict=True):
                keep = np.isfinite(values)
                if keep.all():
                    index = every
                elif keep.any():
                    index = [rr.TimeColumn(TIMELINE, duration=times[keep])]
                    values = values[keep]
                else:
                    continue
                self.stream.send_columns(
                    entity, indexes=index, columns=rr.Scalars.columns(scalars=values)
                )
        if self._texts[0]:
            self.stream.send_columns(
                "gait/events",
                indexes=[rr.TimeColumn(TIMELINE, duration=np.asarray(self._texts[0]))],
                columns=rr.TextLog.columns(text=self._texts[1]),
            )
            self._texts = ([], [])
        if self._poses:
            n, self._poses = self._poses, 0
            index = [rr.TimeColumn(TIMELINE, duration=self._pose_times[:n])]
            for geom, name, body, product in zip(
                self._geoms, self._names, self._geom_bodies, self._geom_maps, strict=True
            ):
                # Both are fresh arrays: rerun never holds a view of the reused buffers.
                translation = self._xpos[:n, geom].copy()
                quaternion = self._xquat[:n, body] @ product
                self.stream.send_columns(
                    f"walker/geoms/{name}",
                    indexes=index,
                    columns=rr.Transform3D.columns(translation=translation, quaternion=quaternion),
                )


def _right_product(b: np.ndarray) -> np.ndarray:
    """M with a M = the product a b of MuJoCo (w, x, y, z) quaternions, in rerun's (x, y, z, w)."""
    w, x, y, z = b
    return np.array([[x, y, z, w], [w, -z, y, -x], [z, w, -x, -y], [-y, x, w, -z]])
