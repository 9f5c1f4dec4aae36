"""One subject walking for a while at a fixed device setting: the figures of `bilo walk`.

The walk starts with an unassisted warm-up (start-up transients are not scored); with a device
worn ("unpowered" or "powered") the warm-up wears it unpowered and a powered device switches on
after it. The device is sized from the subject's body mass (`sim.exo`). Figures are means over the
scored window that follows.
"""

import time
from dataclasses import dataclass
from typing import Any, Literal

import mujoco

from bilo.errors import ConfigError
from bilo.progress import Progress
from bilo.validation import check_int, check_range
from sim.gait import summarize
from sim.recording import WalkRecorder
from sim.subjects import subject as make_subject
from sim.walker import PersonKind, Walker, WalkerConfig

ExoMode = Literal["none", "unpowered", "powered"]
TICKS_PER_CHUNK = 250
# One bare burst of this many control ticks after each chunk of walking, after a few untimed
# ones: 12% more wall time, not counted as the walk's.
BARE_BURST_TICKS = TICKS_PER_CHUNK // 10
BARE_WARMUP_TICKS = 5
# `switch` walks in chunks of 0.2 s (tracking person), so a switch lands within one chunk.
SWITCH_TICKS = 25
SWITCH_WARMUP_S = 20.0
# `push`'s default duration: a short shove, as in perturbation studies of walking.
PUSH_S = 0.1


@dataclass(frozen=True)
class WalkConfig:
    """What to walk.

    Attributes:
        subject: subject number.
        exo: "none" (no device worn), "unpowered" (worn, 150 kPa, never ON) or "powered" (the
            pneumatic device on the seed's timing law, `sim.exo`).
        p: actuation onset for "powered".
        minutes: scored walking time after the warm-up.
        warmup_s: unassisted walking before the scored window.
        assist_fraction: the device's sizing (`sim.exo.ExoConfig.assist_fraction`), fitted to
            the person's gait (`WalkerConfig.fitted_exo`): its torque at ON
            pressure and peak late-stance dorsiflexion, as a fraction of 1.6 N m/kg x body mass.
        person: the gait controller (`WalkerConfig.person`): "tracking" (the default, route (a))
            or "reflex" (muscles and reflexes, route (b); see `experiments/reflex_search/`).
        belt_gain: how hard the tracking person keeps its place on the belt
            (`WalkerConfig.belt_gain`; 0, the default: its own pace).
        slack_dorsiflexion_deg: the ankle angle up to which the device's strap is slack at OFF
            pressure (`WalkerConfig.fitted_exo`; None, the default: the person's fit).
        motor_noise: the tracking person's torque fluctuations (`WalkerConfig.motor_noise`;
            0, the default: none), drawn with noise seed 0.
    """

    subject: int = 0
    exo: ExoMode = "none"
    p: float | None = None
    minutes: float = 1.0
    warmup_s: float = 20.0
    assist_fraction: float = 0.5
    person: PersonKind = "tracking"
    belt_gain: float = 0.0
    slack_dorsiflexion_deg: float | None = None
    motor_noise: float = 0.0

    def __post_init__(self) -> None:
        check_int("subject", self.subject, 0)
        if self.exo not in ("none", "unpowered", "powered"):
            raise ConfigError(f"exo must be none, unpowered or powered (got {self.exo!r})")
        if (self.exo == "powered") != (self.p is not None):
            raise ConfigError("p is given exactly when exo is powered")
        if self.p is not None:
            check_range("p", self.p, 0.0, 0.63)
        check_range("minutes", self.minutes, 0.0, 600.0, low_open=True)
        check_range("warmup_s", self.warmup_s, 5.0, 600.0)
        check_range("assist_fraction", self.assist_fraction, 0.0, 1.0, low_open=True)
        if self.slack_dorsiflexion_deg is not None and self.exo == "none":
            raise ConfigError("slack_dorsiflexion_deg fits the device's strap: exo is none")
        # Checks the person's name, its belt gain and the device's fit, with their messages.
        self.walker_config().fitted_exo(self.assist_fraction, self.slack_dorsiflexion_deg)

    def walker_config(self) -> WalkerConfig:
        """How the walker is run."""
        return WalkerConfig(
            person=self.person, belt_gain=self.belt_gain, motor_noise=self.motor_noise
        )


class BareClock:
    """Times plain `mj_step` of the walker's model on the walk's own states, beside the walk.

    After every chunk of walking, a scratch copy of the walker's present state steps `ticks`
    control ticks' worth of physics steps with nothing else, batched as the walk batches them.
    Timing bare stepping on the states the walk passes through (contacts, a loaded or swinging
    leg) and in short bursts spread over the walk, rather than once from the start pose, lets
    both figures see the same machine: a single burst at the start, on a body that then fell and
    lay on the floor, gave ratios that scattered from 0.4 to 0.9 between identical walks. Short
    bursts after every chunk rather than a chunk-long one after every tenth: on the shared
    containers of 2026-12-20, whose speed drifted by a third within seconds, one-minute walks
    with ten times fewer bursts gave ratios from 0.54 to 0.69 between identical walks. Each
    burst first steps `BARE_WARMUP_TICKS` ticks untimed, because a burst's first steps run on
    cold caches: timed from the first, 25-tick bursts read 8% slower than the steady rate (and
    a ratio so much higher); warmed, their median came within 2% of that of chunk-long bursts.
    """

    def __init__(self, walker: Walker, ticks: int = BARE_BURST_TICKS) -> None:
        self._walker = walker
        self._scratch = mujoco.MjData(walker.model)
        self._ticks = ticks
        self.steps = 0
        # Timed bare stepping, and all the time the bursts took (their warm-up and copying too),
        # which is not the walk's.
        self.seconds = 0.0
        self.spent_s = 0.0

    def chunk_done(self) -> None:
        """Call after each chunk of walking; times a burst unless the walker fell."""
        if not self._walker.fell:
            self.burst()

    def burst(self) -> None:
        walker, scratch = self._walker, self._scratch
        model, data = walker.model, walker.data
        start = time.perf_counter()
        scratch.time = data.time
        scratch.qpos[:] = data.qpos
        scratch.qvel[:] = data.qvel
        scratch.act[:] = data.act
        scratch.ctrl[:] = data.ctrl
        # The solver's warm start too, or its first steps would iterate more than the walk's.
        scratch.qacc_warmstart[:] = data.qacc_warmstart
        substeps = walker.config.ticks
        for _ in range(BARE_WARMUP_TICKS):
            mujoco.mj_step(model, scratch, nstep=substeps)
        begin = time.perf_counter()
        for _ in range(self._ticks):
            mujoco.mj_step(model, scratch, nstep=substeps)
        end = time.perf_counter()
        self.seconds += end - begin
        self.spent_s += end - start
        self.steps += self._ticks * substeps

    @property
    def steps_per_s(self) -> float:
        return self.steps / self.seconds if self.seconds > 0 else float("nan")


def walk(
    config: WalkConfig, progress: Progress | None = None, recorder: WalkRecorder | None = None
) -> dict[str, Any]:
    """Walk and return the JSON object of `bilo walk` (see `interface.md`).

    With a `recorder`, the walk is recorded at its rates (timeline: walking time).
    """
    walking = make_subject(config.subject)
    mass = walking.body.mass_kg
    person = config.walker_config()
    exo = (
        None
        if config.exo == "none"
        else person.fitted_exo(config.assist_fraction, config.slack_dorsiflexion_deg)
    )
    walker = Walker(walking, person, exo=exo)
    if recorder is not None:
        recorder.follow(walker)
    bare = BareClock(walker)
    total = config.warmup_s + 60.0 * config.minutes
    if progress is not None:
        progress.start(f"walk subject {config.subject}", total, "s")
    begin = time.perf_counter()
    _advance(walker, config.warmup_s, bare, progress, total, recorder)
    if config.exo == "powered":
        walker.set_device("powered", config.p)
    start_t, start_x = walker.time, float(walker.data.qpos[0])
    walker.metabolics.reset_totals()
    _advance(walker, total, bare, progress, total, recorder)
    if bare.steps == 0:
        # A walk shorter than one chunk (or one that fell in its first) still gets a figure.
        bare.burst()
    wall = time.perf_counter() - begin - bare.spent_s
    if progress is not None:
        progress.finish()
    scored = summarize(walker.gait.window(start_t), mass)
    duration = walker.time - start_t
    metabolic_ok = walker.metabolics.duration_s > 0
    steps = walker.physics_steps
    return {
        "subject": config.subject,
        "person": config.person,
        "belt_gain": config.belt_gain,
        "motor_noise": config.motor_noise,
        "slack_dorsiflexion_deg": None if exo is None else exo.slack_dorsiflexion_deg,
        "p": config.p,
        "exo": config.exo,
        "minutes": config.minutes,
        "fell": walker.fell,
        "fell_at_s": walker.time if walker.fell else None,
        "diverged": walker.diverged,
        "speed_mps": (float(walker.data.qpos[0]) - start_x) / duration if duration > 0 else None,
        "stride_time_s": _finite(scored.stride_time_s),
        "toe_off_fraction": _finite(scored.toe_off_fraction),
        "peak_ankle_moment_nm_per_kg": _finite(scored.peak_ankle_moment_nm_per_kg),
        "peak_ankle_power_w_per_kg": _finite(scored.peak_ankle_power_w_per_kg),
        "exo_peak_torque_nm_per_kg": _finite(scored.exo_peak_torque_nm_per_kg),
        "metabolic_gross_w_per_kg": walker.metabolics.gross_w_per_kg() if metabolic_ok else None,
        "metabolic_net_w_per_kg": walker.metabolics.net_w_per_kg() if metabolic_ok else None,
        "metabolic_raw_rigid_net_w_per_kg": (
            walker.metabolics.raw_net_w_per_kg() if metabolic_ok else None
        ),
        "metabolic_standing_w_per_kg": walker.metabolics.config.standing_w_per_kg,
        "metabolic_net_by_joint_w_per_kg": (
            walker.metabolics.net_by_joint_w_per_kg() if metabolic_ok else None
        ),
        "late_stance_positive_work_share": {
            "ankle": _finite(scored.late_stance_work_share_ankle),
            "knee": _finite(scored.late_stance_work_share_knee),
            "hip": _finite(scored.late_stance_work_share_hip),
        },
        "joint_work_j_per_kg_per_stride": {
            joint: {name: _finite(value) for name, value in work.items()}
            for joint, work in scored.joint_work_j_per_kg.items()
        },
        "strides": scored.strides,
        "height_m": walking.body.height_m,
        "mass_kg": mass,
        "physics_steps": steps,
        "steps_per_s": steps / wall,
        "bare_steps_per_s": bare.steps_per_s,
        "realtime_factor": walker.time / wall,
    }


def _advance(
    walker: Walker,
    until: float,
    bare: BareClock,
    progress: Progress | None,
    total: float,
    recorder: WalkRecorder | None = None,
) -> None:
    while walker.time < until - 1e-9 and not walker.fell:
        if recorder is None:
            walker.step(TICKS_PER_CHUNK)
        else:
            recorder.walk(TICKS_PER_CHUNK)
        bare.chunk_done()
        if progress is not None:
            progress.update(walker.time, "fell" if walker.fell else "")


def _finite(value: float) -> float | None:
    return value if value == value else None


def walk_until(walker: Walker, time_s: float, ticks: int = SWITCH_TICKS) -> None:
    """Walk in steps of `ticks` control ticks until the walk's time reaches `time_s` (within a
    step) or the walker falls."""
    while walker.time < time_s - 1e-9 and not walker.fell:
        walker.step(ticks)


@dataclass(frozen=True)
class Switch:
    """What an abrupt change of the device's onset did to a walk (`switch`).

    Attributes:
        fell_before: the walker fell before the switch.
        fell: the walker fell, before or after it.
        switched_at_s: the walk's time at the switch.
        fell_s_after: seconds from the switch to a fall after it, else None.
    """

    fell_before: bool
    fell: bool
    switched_at_s: float
    fell_s_after: float | None


def switch(
    walker: Walker,
    first: float,
    hold_s: float,
    second: float,
    after_s: float,
    warmup_s: float = SWITCH_WARMUP_S,
    at_heel_strike: bool = False,
) -> Switch:
    """Walk `warmup_s` with the device idle, `hold_s` powered at onset `first`, then `after_s`
    at onset `second` (an abrupt change of assistance, as an optimizer's step or a valve's fault
    makes one). `walker` must wear a device; the walk stops at a fall. `at_heel_strike`: the
    second onset is taken by each leg at its next heel strike, as the sim backend gives its
    settings (`Walker.set_device`), instead of at the next control tick.
    """

    walk_until(walker, warmup_s)
    walker.set_device("powered", first)
    walk_until(walker, warmup_s + hold_s)
    fell_before = walker.fell
    switched = walker.time
    walker.set_device("powered", second, at_heel_strike=at_heel_strike)
    walk_until(walker, switched + after_s)
    return Switch(
        fell_before=fell_before,
        fell=walker.fell,
        switched_at_s=switched,
        fell_s_after=walker.time - switched if walker.fell and not fell_before else None,
    )


@dataclass(frozen=True)
class Push:
    """What a horizontal push on the trunk did to a walk (`push`).

    Attributes:
        fell_before: the walker fell before the push.
        fell: the walker fell, before or after it.
        pushed_at_s: the walk's time when the push began.
        phase: the right leg's gait phase then (time since its heel strike over the stride).
        fell_s_after: seconds from the push's start to a fall after it, else None.
    """

    fell_before: bool
    fell: bool
    pushed_at_s: float
    phase: float
    fell_s_after: float | None


def push(
    walker: Walker,
    impulse_ns: float,
    at_s: float,
    duration_s: float = PUSH_S,
    after_s: float = 10.0,
) -> Push:
    """Walk until `at_s`, push the trunk forward (`impulse_ns` > 0, N s) or backward (< 0) with a
    constant horizontal force at its centre of mass for `duration_s`, then walk `after_s` more;
    the walk stops at a fall.

    The force lasts a whole number of control ticks and is scaled so that the impulse is exact;
    the trunk's velocity changes by about impulse / body mass at first. The walker walks tick by
    tick up to `at_s`, so the push can start at any moment of the stride.
    """
    check_range("duration_s", duration_s, 0.0, 1.0, low_open=True)
    check_range("after_s", after_s, 0.0, None)
    walk_until(walker, at_s, ticks=1)
    fell_before = walker.fell
    started = walker.time
    phase = walker.person.phase("r", started)
    ticks = max(1, round(duration_s / walker.tick_s))
    torso = walker.model.body("torso").id
    walker.data.xfrc_applied[torso, 0] = impulse_ns / (ticks * walker.tick_s)
    walker.step(ticks)
    walker.data.xfrc_applied[torso, 0] = 0.0
    walk_until(walker, started + after_s)
    return Push(
        fell_before=fell_before,
        fell=walker.fell,
        pushed_at_s=started,
        phase=phase,
        fell_s_after=walker.time - started if walker.fell and not fell_before else None,
    )
