"""Stride-by-stride gait figures from force-plate events and the person's ankle mechanics.

A stride of a leg runs from one of its heel strikes to the next. Peaks are accumulated online
(a 60-minute walk has nearly a million control ticks) and kept per stride; summaries average over
the strides that start inside a scored window, so the start-up does not count.

Each stride also keeps the positive and the negative work of the person's hip, knee and ankle in
its stance (heel strike to the force plates' toe off) and its swing (`JOINT_WORK`): the walker's
mechanics beside the figures a gait lab reports per joint (e.g. Winter 1991, "The Biomechanics
and Motor Control of Human Gait", where a person's ankle does most of the positive work at
push-off and the knee mostly absorbs).
"""

from dataclasses import dataclass

import numpy as np

from sim.body import JOINTS, SIDES
from sim.forceplate import GaitEvent

# The keys of one joint's work in `GaitSummary.joint_work_j_per_kg`.
JOINT_WORK = tuple(
    f"{phase}_{sign}" for phase in ("stance", "swing") for sign in ("positive", "negative")
)


@dataclass(frozen=True)
class Stride:
    """One stride of one leg. Moments and powers are the person's own, plantarflexion positive."""

    side: str
    start: float
    end: float
    toe_off: float | None
    peak_ankle_moment_nm: float
    peak_ankle_power_w: float
    peak_exo_torque_nm: float
    positive_ankle_work_late_stance_j: float
    positive_hip_work_late_stance_j: float
    positive_knee_work_late_stance_j: float
    # Stance positive and negative work of the hip, knee and ankle, then the same in swing, J;
    # negative work as a positive number (index 6 * phase + 2 * joint + sign).
    joint_work_j: tuple[float, ...]

    @property
    def duration(self) -> float:
        return self.end - self.start

    @property
    def toe_off_fraction(self) -> float | None:
        if self.toe_off is None:
            return None
        return (self.toe_off - self.start) / self.duration


class _Accumulator:
    __slots__ = (
        "ankle_work",
        "exo",
        "hip_work",
        "knee_work",
        "moment",
        "power",
        "start",
        "toe_off",
        "work",
    )

    def __init__(self, start: float) -> None:
        self.start = start
        self.toe_off: float | None = None
        self.moment = 0.0
        self.power = 0.0
        self.exo = 0.0
        self.ankle_work = 0.0
        self.hip_work = 0.0
        self.knee_work = 0.0
        self.work = [0.0] * 12


class GaitRecorder:
    """Collects strides; call `events` with each tick's new gait events and `sample` each tick."""

    def __init__(self) -> None:
        self.strides: list[Stride] = []
        self._open: dict[str, _Accumulator | None] = {side: None for side in SIDES}

    def events(self, events: list[GaitEvent]) -> None:
        for event in events:
            acc = self._open[event.side]
            if event.kind == "toe_off":
                if acc is not None and acc.toe_off is None:
                    acc.toe_off = event.time
                continue
            if acc is not None:
                self.strides.append(
                    Stride(
                        event.side,
                        acc.start,
                        event.time,
                        acc.toe_off,
                        acc.moment,
                        acc.power,
                        acc.exo,
                        acc.ankle_work,
                        acc.hip_work,
                        acc.knee_work,
                        tuple(acc.work),
                    )
                )
            self._open[event.side] = _Accumulator(event.time)

    def sample(
        self,
        dt: float,
        torques: list[float],
        powers: list[float],
        exo: tuple[float, float],
        late_stance: tuple[bool, bool],
    ) -> None:
        """One tick: the person's mean joint torques (N m) and powers (W) over the tick (hip,
        knee, ankle; right, left; `sim.meter`)."""
        opened = self._open
        for i, acc in enumerate((opened["r"], opened["l"])):
            if acc is None:
                continue
            j = 3 * i
            # The model's ankle is dorsiflexion-positive; plantarflexion moments are negative.
            ankle = torques[j + 2]
            power = powers[j + 2]
            if -ankle > acc.moment:
                acc.moment = -ankle
            if power > acc.power:
                acc.power = power
            if -exo[i] > acc.exo:
                acc.exo = -exo[i]
            hip = powers[j]
            knee = powers[j + 1]
            # Unrolled, with conditionals: a loop or max() per tick costs more than the rest.
            work = acc.work
            b = 0 if acc.toe_off is None else 6
            if hip > 0.0:
                work[b] += hip * dt
            else:
                work[b + 1] -= hip * dt
            if knee > 0.0:
                work[b + 2] += knee * dt
            else:
                work[b + 3] -= knee * dt
            if power > 0.0:
                work[b + 4] += power * dt
            else:
                work[b + 5] -= power * dt
            if late_stance[i]:
                # Only the positive work counts.
                if power > 0.0:
                    acc.ankle_work += power * dt
                if hip > 0.0:
                    acc.hip_work += hip * dt
                if knee > 0.0:
                    acc.knee_work += knee * dt

    def window(self, start: float, end: float = float("inf")) -> list[Stride]:
        """Strides that begin at or after `start` and end by `end`."""
        return [s for s in self.strides if s.start >= start and s.end <= end]


@dataclass(frozen=True)
class GaitSummary:
    """Means over the strides of a window (per kg where named so)."""

    strides: int
    stride_time_s: float
    toe_off_fraction: float
    peak_ankle_moment_nm_per_kg: float
    peak_ankle_power_w_per_kg: float
    exo_peak_torque_nm_per_kg: float
    late_stance_work_share_ankle: float
    late_stance_work_share_hip: float
    late_stance_work_share_knee: float
    # Mean over the strides of each joint's work per stride of one leg, J/kg, by `JOINTS`
    # then `JOINT_WORK` (e.g. ``["hip"]["stance_positive"]``); NaN without strides.
    joint_work_j_per_kg: dict[str, dict[str, float]]


def summarize(strides: list[Stride], mass_kg: float) -> GaitSummary:
    """Average the strides of a window; NaN where no stride had the figure."""
    if not strides:
        nan = float("nan")
        empty = {joint: dict.fromkeys(JOINT_WORK, nan) for joint in JOINTS}
        return GaitSummary(0, nan, nan, nan, nan, nan, nan, nan, nan, empty)
    toe = [s.toe_off_fraction for s in strides if s.toe_off_fraction is not None]
    work = np.array(
        [
            [
                s.positive_ankle_work_late_stance_j,
                s.positive_hip_work_late_stance_j,
                s.positive_knee_work_late_stance_j,
            ]
            for s in strides
        ]
    ).sum(axis=0)
    share = work / work.sum() if work.sum() > 0 else np.full(3, np.nan)
    # Indexed [phase, joint, sign], as `Stride.joint_work_j`.
    per_stride = np.mean([s.joint_work_j for s in strides], axis=0).reshape(2, 3, 2) / mass_kg
    joint_work = {
        joint: {name: float(per_stride[k // 2, j, k % 2]) for k, name in enumerate(JOINT_WORK)}
        for j, joint in enumerate(JOINTS)
    }
    return GaitSummary(
        strides=len(strides),
        stride_time_s=float(np.mean([s.duration for s in strides])),
        toe_off_fraction=float(np.mean(toe)) if toe else float("nan"),
        peak_ankle_moment_nm_per_kg=float(np.mean([s.peak_ankle_moment_nm for s in strides]))
        / mass_kg,
        peak_ankle_power_w_per_kg=float(np.mean([s.peak_ankle_power_w for s in strides])) / mass_kg,
        exo_peak_torque_nm_per_kg=float(np.mean([s.peak_exo_torque_nm for s in strides])) / mass_kg,
        late_stance_work_share_ankle=float(share[0]),
        late_stance_work_share_hip=float(share[1]),
        late_stance_work_share_knee=float(share[2]),
        joint_work_j_per_kg=joint_work,
    )
