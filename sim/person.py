"""The simulated person: a gait controller behind one `Person` interface.

`TrackingPerson` (route (a) of issue 3) tracks normative sagittal joint angles (`reference.py`)
as functions of the gait phase, the phase of each leg reset at its heel strike. It is a low-gain
PD law plus feedforward:

* stance ankle: the normative ankle moment as feedforward (the push-off), plus a low-gain PD on
  the normative ankle angle. The feedforward is scaled by 1 + c_s * (v_target - v) (v: the
  stride-averaged speed), so a slower walker pushes harder, and from standstill by an extra
  `startup_push` that fades out over the first `STARTUP_S`: the gaits found need the full
  normative push to get going (without it subjects 0-7 fell in the first seconds) but about
  half of it once walking. This replaced a bounded speed integral whose searched gain had the
  wrong sign: it ran to its lower bound in 10-13 s for a walker slower than 1.2 m/s (the same
  half push), but drove a faster one ever faster (1.43 m/s by 60 s), a positive feedback.
  The speed term holds the speed near, not at, 1.2 m/s (2026-12-15,
  `experiments/gait_search/README.md`). A person on a treadmill must keep the belt's pace or
  walk off it: with `belt_gain` c_b > 0 the factor also has c_b * d (d: how far the person has
  fallen behind its place on the belt, the integral of v_target - v from the end of the
  start-up, the place it then took), which holds the mean speed at the belt's. Off (0) in
  the shipped person, whose pace moves with the device's onset by 2-6%
  (`experiments/landscapes/README.md`);
* stance knee: a PD on the normative knee angle, compliant enough (stiffness 3.6 M g L per rad)
  to flex under load at heel strike;
* stance hip: holds the trunk upright (SIMBICON, Yin, Loken and van de Panne 2007), and cancels
  the swing hip's reaction on the trunk;
* swing hip: the normative thigh angle in the world frame plus foot placement
  c_d * d + c_v * (v - v_target) (d: hip ahead of the stance ankle, v: hip velocity): a step
  placed further ahead when the body moves faster, the balance reaction of people (Hof 2008,
  Hum Mov Sci 27:112-125, places the foot by the extrapolated centre of mass, about 0.3 rad
  per m/s of a leg's angle). The search left both gains low. Raising either one by hand
  traded one failure for another (`experiments/switch_robustness/README.md`); the shipped
  gains come from a search with such abrupt switches in its cost, and keep their feet in all
  of them;
* swing ankle: the normative foot pitch in the world frame, so the toe clears the ground.

The references are the person's own: the normative curves plus a smooth offset per joint (a mean
and two harmonics, `reference_offset`, the `*_ref_*_deg` gains), searched with the other gains
(`experiments/gait_search/frontier.py --references`). Winter's curves are an ensemble average of
people, not the motion this body's dynamics carry: tracked as they are, the PD laws fight the
body's own swing and roll-over, and the joints do several times a person's work. Offsets of a
few degrees, with the angles still within about 8 degrees RMS of Winter's (the search's penalty
measures against the normative curves), took the net metabolic power from 7.4-8.5 W/kg to
4.3-4.5 (60 s walks of subjects 0-15 on the shared gains; 2026-12-21,
`experiments/gait_search/README.md`).

Gait events come from the force plates. A heel strike counts only with the swing foot ahead and
after `min_swing_s` of swing. A stance leg swings once its foot has left the floor and the other
leg is in stance, so a toe off just before the other heel strike waits for it, and not early in
its stance (`MIN_STANCE`), where a foot that leaves the floor has bounced. When the other
heel lands early, the stance leg's references go on from the normative phase of that event
(`CONTRA_HEEL_STRIKE`), so that its push-off falls in double support.

The gains are dimensionless and shared by all subjects; `experiments/gait_search/` holds the
CMA-ES search that set them, with assisted walks in its cost. A subject may walk with a few of
them calibrated to its own gait (`sim.calibration`, `bilo calibrate`).

The person responds to an exoskeleton in two ways. At once, its ankle feedforward drops by a
fraction `reflex_unloading` of the device's present torque (force feedback from the unloaded
plantarflexors; the fraction, 0.5, is our assumption). Stride by stride, its feedforward in each
phase bin moves towards the normative moment minus the rest of the device's torque measured in
that bin, with a time constant of `adapt_strides` strides (a subject parameter). Adapted, the
person's and the device's moments add up to the normative one: people keep their net ankle
moment nearly invariant with a powered orthosis and let it do part of the work (Kao, Lewis and
Ferris 2010, J Biomech 43:203-209). The adaptation is one-sided: the person learns to let the
device work over many strides, but where the device helped less in the last stride than the
feedforward counts on, it takes the effort back at the next heel strike (our assumption: a
missing push is felt within the stride). Taken back at the subject's slow rate, the effort the
device had taken over was missing for several strides when the assistance stopped, and 6 of 56
walks from onset 0.13 to 0.58 fell (subjects 1, 4, 5; 2026-12-21,
`experiments/switch_robustness/`).

The stance ankle's commanded moment (the feedforward less the unloading) can follow its target
through a first-order lag, `activation_s`, as a muscle's force follows its excitation (time
constants of tens of ms; Zajac 1989, Crit Rev Biomed Eng 17:359-411). The default, 0, commands
it at once, as the shipped calibrations and landscapes were found; with a lag the person's moment
no longer drops within the tick the device's torque comes in
(`experiments/landscapes/activation.py`). The PD terms act at once either way.

A person's strides are never quite alike (stride time varies by a few percent from one to the
next); this one's are, to well under 1%, so that its steady cost at one device setting is that of
one limit cycle, which can change abruptly from one onset to the next. `motor_noise` (default 0:
none, the shipped walker's) adds to each joint's torque an Ornstein-Uhlenbeck fluctuation of SD
`motor_noise` times M g L and correlation time `MOTOR_NOISE_TAU_S`, drawn from the person's own
seeded generator once the start-up has faded (`STARTUP_S`). It is the person's torque, so the
metabolic model charges its work; the level is ours, set by the stride variability it gives, not
a measured torque noise.

Why route (a) is the default: it was the first that walked, and its landscapes are measured and
shipped. Route (b), `sim.reflex.ReflexPerson` (muscles with compliant tendons under Geyer and
Herr's reflexes), is the second `Person` (`bilo walk --person reflex`); it meets the issue's gait
ranges too, but its metabolic power (7.3-7.7 W/kg net) is further from a person's than this one's
and the device helps it only at early onsets (`experiments/reflex_search/README.md`).
`experiments/walk_benchmark/README.md` has what route (a) measures.
"""

import math
from dataclasses import dataclass, fields
from typing import Protocol

import numba
import numpy as np

from bilo.errors import ConfigError
from bilo.validation import check_range
from sim import reference
from sim.body import GRAVITY, SIDES
from sim.forceplate import GaitEvent

PHASE_BINS = 200
# The terms of a joint's own reference offset (`reference_offset`), in `TrackingGains`' names.
REFERENCE_TERMS = ("mean", "cos1", "sin1", "cos2", "sin2")
REFERENCE_OFFSETS = tuple(
    f"{joint}_ref_{term}_deg" for joint in ("hip", "knee", "ankle") for term in REFERENCE_TERMS
)
DEG = math.pi / 180.0
# Toe off of the normative curves (Winter 1991: about 62% of the stride). The references of the
# stance leg run on time since heel strike and hold at this phase if stance lasts longer; those of
# the swing leg run on time since toe off over the normative swing duration, so an early or late
# toe off does not leave a swinging leg on stance-phase targets.
REFERENCE_TOE_OFF = 0.62
# The other leg's heel strike in the normative stride (Winter 1991: at about 50%).
CONTRA_HEEL_STRIKE = 0.5
# A foot that leaves the floor within this fraction of the preferred stride after its heel strike
# has bounced, not toed off (stance lasts about 60% of a stride): its leg stays in stance. Swinging
# it sent a loaded leg into swing when it landed again, and the walker fell within a stride
# (subjects 1, 4 and 5 on losing the device's assistance, 2026-12-21).
MIN_STANCE = 0.25
# The push-off's extra feedforward from standstill (`startup_push`) fades to nothing over this
# time; the searched gaits settle within it (module docstring).
STARTUP_S = 10.0
# The treadmill's belt speed in the seed's study (`physiology.md`): the speed a person keeps.
BELT_SPEED_MPS = 1.2
# The longest plantarflexor activation lag accepted (`TrackingPerson`'s `activation_s`), s: a
# few times a muscle's deactivation time constant.
MAX_ACTIVATION_S = 0.2
# The largest place-keeping gain accepted (`TrackingPerson`'s `belt_gain`), of the push-off per
# metre behind: at 5 a person 0.1 m behind pushes half as hard again.
MAX_BELT_GAIN = 5.0
# The place-keeping term's bound, of the push-off: a person knocked far back (a stumble, a
# fall's start) pushes at most this much harder, instead of winding up.
BELT_PUSH_LIMIT = 0.5
# Its bound ahead of the place, of the push-off: a person pushed ahead by the device eases off
# by at most this much. Its push-off also carries its balance: eased by up to half (the bound
# behind), the person run 0.40-0.46 m ahead by the stronger assistance throttled its push to
# 0.24-0.28 and, when the help went, 16 of 24 such walks fell; eased by at most a quarter, 4 of
# 24, the landscapes hardly moved (2026-12-25, `experiments/switch_robustness/README.md`).
BELT_EASE_LIMIT = 0.25
# Motor noise (`TrackingPerson`'s `motor_noise`): the correlation time of the torque fluctuations
# added to each joint, s. A muscle's force fluctuates mostly below about 10 Hz, its twitch and
# activation low-passing the motor units' firing; 50 ms is our choice within that.
MOTOR_NOISE_TAU_S = 0.05
# The largest motor noise accepted, of M g L: at 0.01 the walker's stride time already varies as
# much as a person's (CV 1.5-1.7%) and some walks fall (`experiments/landscapes/README.md`).
MAX_MOTOR_NOISE = 0.02


class Person(Protocol):
    """What a walker needs of a person: joint torques from the body's state, each control tick."""

    stance: dict[str, bool]
    target_speed: float

    @property
    def trunk_lean_rad(self) -> float:
        """The trunk's forward lean the walk starts with."""

    def phase(self, side: str, time: float) -> float:
        """The leg's gait phase (0 at its heel strike, 1 at the next)."""

    def reset(self, time: float) -> None:
        """Start walking at `time` with the right leg at heel strike."""

    def control(
        self,
        time: float,
        qpos: np.ndarray,
        qvel: np.ndarray,
        grf: tuple[float, float],
        events: list[GaitEvent],
        exo_torque: tuple[float, float],
    ) -> None:
        """Compute this tick's actuator commands and write them into the attached arrays.

        `qpos` and `qvel` are MuJoCo's own arrays (root x, z, pitch, then the joints in the
        order of `Walker.joint_angles`): read them during the call, never keep them.
        """

    def attach(self, ctrl: np.ndarray, biasprm: np.ndarray) -> None:
        """Write the commands into these arrays from now on: MuJoCo's `ctrl` and the actuators'
        affine bias parameters (`actuator_biasprm`), rows 0-5 the person's joints in the order
        of `Walker.joint_angles`. Inside each physics step, force = ctrl - kp q - kd qdot, with
        -kp in column 1 and -kd in column 2. Until attached, a person writes into arrays of its
        own of that shape.

        Writing in place saves the walker a copy of each command per tick.
        """

    def fibre_power(self) -> tuple[float, float] | None:
        """Mechanical power of the person's muscle fibres over the last tick, summed over the
        muscles that shortened (positive work) and over those that lengthened (the negative
        work, as a positive number), W; None for a person driven by joint torques, whose
        fibres' work the metabolic model infers from the joints (`sim.metabolics`)."""


# Rows of `TrackingPerson._tables`, the normative references over `PHASE_BINS` bins, rad and
# rad per stride: hip, its derivative, knee, its derivative, ankle, and the foot's pitch.
HIP, HIP_D, KNEE, KNEE_D, ANKLE, FOOT = range(6)
# Entries of `TrackingPerson._gains`: the gains in SI units (`TrackingGains` times M g L or its
# damping scale), then the constants the control law reads.
(
    TORSO_KP,
    TORSO_KD,
    TORSO_LEAN,
    SWING_HIP_KP,
    SWING_HIP_KD,
    SWING_KNEE_KP,
    SWING_KNEE_KD,
    SWING_ANKLE_KP,
    SWING_ANKLE_KD,
    STANCE_KNEE_KP,
    STANCE_KNEE_KD,
    STANCE_ANKLE_KP,
    STANCE_ANKLE_KD,
    THIGH_OFFSET,
    FOOT_CD,
    FOOT_CV,
    TARGET_SPEED,
    UNLOADING,
    THIGH_LEN,
    SHANK_LEN,
) = range(20)


@numba.njit(cache=True)
def reference_phase_of(
    stance: bool, own_hs: float, other_hs: float, last_to: float, time: float, stride: float
) -> float:
    """The phase at which a leg's normative references are read (see REFERENCE_TOE_OFF)."""
    if stance:
        own = (time - own_hs) / stride
        if other_hs > own_hs:
            own = max(own, CONTRA_HEEL_STRIKE + (time - other_hs) / stride)
        return min(own, REFERENCE_TOE_OFF)
    swing = (1.0 - REFERENCE_TOE_OFF) * stride
    return REFERENCE_TOE_OFF + (1.0 - REFERENCE_TOE_OFF) * min((time - last_to) / swing, 0.999)


@numba.njit(cache=True)
def ankle_x(qpos: np.ndarray, leg: int, thigh_len: float, shank_len: float) -> float:
    """Horizontal position of leg's (0 right, 1 left) ankle, from planar kinematics."""
    j = 3 + 3 * leg
    pitch = qpos[2]
    thigh = qpos[j] - pitch
    shank = thigh - qpos[j + 1]
    return qpos[0] + thigh_len * math.sin(thigh) + shank_len * math.sin(shank)


@numba.njit(cache=True)
def _drive(drive: np.ndarray, leg: int, target: float, follow: float) -> None:
    """One tick of the first-order lag of `drive[leg]` towards `target` (`_track`)."""
    # Assigned when it follows at once, so that no lag is the plain command to the last bit.
    drive[leg] = target if follow >= 1.0 else drive[leg] + follow * (target - drive[leg])


# Compiled because the law ran in Python at about a fifth of the walker's time, as much as a
# third of the physics steps (py-spy, 2026-12-20); numba's dispatcher takes about 70 ns per
# argument, so the legs' state travels as scalars and the tables as a few arrays.
@numba.njit(cache=True)
def _track(
    time: float,
    stance_r: bool,
    stance_l: bool,
    hs_r: float,
    hs_l: float,
    to_r: float,
    to_l: float,
    stride: float,
    push: float,
    exo_r: float,
    exo_l: float,
    grf_r: float,
    grf_l: float,
    qpos: np.ndarray,
    qvel: np.ndarray,
    tables: np.ndarray,
    feedforward: np.ndarray,
    exo_sum: np.ndarray,
    exo_count: np.ndarray,
    gains: np.ndarray,
    ctrl: np.ndarray,
    bias: np.ndarray,
    drive: np.ndarray,
    follow: float,
) -> None:
    """One tick of `TrackingPerson.control` after its gait events: the commands into `ctrl`
    and the affine bias `bias` (MuJoCo's arrays), and the device's torque binned by phase.
    `drive` holds each stance ankle's commanded plantarflexor moment, which moves the fraction
    `follow` of the way to its target each tick (1: at once; `TrackingPerson`'s `activation_s`)."""
    x, pitch = qpos[0], qpos[2]
    vx, pitch_d = qvel[0], qvel[2]
    torso_torque = -(gains[TORSO_KP] * (pitch - gains[TORSO_LEAN]) + gains[TORSO_KD] * pitch_d)
    swing_hip_torque = 0.0
    stance = (stance_r, stance_l)
    hs = (hs_r, hs_l)
    to = (to_r, to_l)
    exo = (exo_r, exo_l)
    for i in range(2):
        j = 3 + 3 * i
        a = 3 * i
        phase = reference_phase_of(stance[i], hs[i], hs[1 - i], to[i], time, stride)
        n = int(phase * PHASE_BINS)
        if stance[i]:
            knee_kp, knee_kd = gains[STANCE_KNEE_KP], gains[STANCE_KNEE_KD]
            ankle_kp, ankle_kd = gains[STANCE_ANKLE_KP], gains[STANCE_ANKLE_KD]
            ctrl[a + 1] = knee_kp * tables[KNEE, n]
            # Plantarflexors pull only: the reflex unloading cannot turn the feedforward into a
            # dorsiflexion moment.
            own = push * feedforward[i, n] - gains[UNLOADING] * exo[i]
            _drive(drive, i, own if own < 0.0 else 0.0, follow)
            ctrl[a + 2] = ankle_kp * tables[ANKLE, n] + drive[i]
            exo_sum[i, n] += exo[i]
            exo_count[i, n] += 1.0
        else:
            # A swinging leg's plantarflexors relax (at the same rate).
            _drive(drive, i, 0.0, follow)
            hip, knee = qpos[j], qpos[j + 1]
            com_d = x - ankle_x(qpos, 1 - i, gains[THIGH_LEN], gains[SHANK_LEN])
            place = gains[FOOT_CD] * com_d + gains[FOOT_CV] * (vx - gains[TARGET_SPEED])
            hip_ref = tables[HIP, n] + gains[THIGH_OFFSET] + place + pitch
            hip_kp, hip_kd = gains[SWING_HIP_KP], gains[SWING_HIP_KD]
            ctrl[a] = hip_kp * hip_ref + hip_kd * (tables[HIP_D, n] / stride + pitch_d)
            swing_hip_torque += ctrl[a] - hip_kp * hip - hip_kd * qvel[j]
            bias[a, 1], bias[a, 2] = -hip_kp, -hip_kd
            knee_kp, knee_kd = gains[SWING_KNEE_KP], gains[SWING_KNEE_KD]
            ctrl[a + 1] = knee_kp * tables[KNEE, n] + knee_kd * tables[KNEE_D, n] / stride
            # The swing foot's pitch is held in the world frame, so the toe clears the floor
            # whatever the shank does.
            shank_world = hip - pitch - knee
            ankle_kp, ankle_kd = gains[SWING_ANKLE_KP], gains[SWING_ANKLE_KD]
            ctrl[a + 2] = ankle_kp * (tables[FOOT, n] - shank_world)
        bias[a + 1, 1], bias[a + 1, 2] = -knee_kp, -knee_kd
        bias[a + 2, 1], bias[a + 2, 2] = -ankle_kp, -ankle_kd
    # Stance hips share the trunk torque by load and cancel the swing hip's reaction.
    grf = (grf_r, grf_l)
    total = 0.0
    legs = 0
    for i in range(2):
        if stance[i]:
            total += grf[i]
            legs += 1
    for i in range(2):
        if stance[i]:
            share = grf[i] / total if total > 1e-6 else 1.0 / legs
            a = 3 * i
            bias[a, 1] = 0.0
            bias[a, 2] = 0.0
            ctrl[a] = share * (torso_torque - swing_hip_torque)


@dataclass(frozen=True)
class TrackingGains:
    """Gains of `TrackingPerson`, made dimensionless by body weight M*g and leg length L.

    A stiffness k here is k * M * g * L newton-metres per radian; a damping b is
    b * M * g * L * sqrt(L / g) N m s/rad; a feedforward factor multiplies the normative moment.
    The `*_ref_*_deg` fields are the person's own reference curves less the normative ones
    (`reference_offset`), degrees.
    """

    torso_kp: float = 1.9631
    torso_kd: float = 0.4147
    torso_lean_deg: float = 4.532
    swing_hip_kp: float = 1.1088
    swing_hip_kd: float = 0.742
    swing_knee_kp: float = 1.5349
    swing_knee_kd: float = 0.6353
    swing_ankle_kp: float = 0.279
    swing_ankle_kd: float = 0.0852
    stance_knee_kp: float = 0.9589
    stance_knee_kd: float = 0.0921
    stance_ankle_kp: float = 0.4496
    stance_ankle_kd: float = 0.0772
    swing_thigh_offset_deg: float = -5.0605
    push_off: float = 0.4071
    speed_push_gain: float = 0.8655
    startup_push: float = 0.8264
    foot_cd: float = 0.0189
    foot_cv: float = 0.0507
    min_swing_s: float = 0.1924
    hip_ref_mean_deg: float = 0.5679
    hip_ref_cos1_deg: float = -2.9096
    hip_ref_sin1_deg: float = 1.2068
    hip_ref_cos2_deg: float = 0.7292
    hip_ref_sin2_deg: float = -1.1793
    knee_ref_mean_deg: float = -2.5053
    knee_ref_cos1_deg: float = -2.5483
    knee_ref_sin1_deg: float = 4.1272
    knee_ref_cos2_deg: float = 2.8816
    knee_ref_sin2_deg: float = -2.3563
    ankle_ref_mean_deg: float = 2.0177
    ankle_ref_cos1_deg: float = 4.1318
    ankle_ref_sin1_deg: float = -0.7144
    ankle_ref_cos2_deg: float = -3.0471
    ankle_ref_sin2_deg: float = 1.5873

    def __post_init__(self) -> None:
        for f in fields(self):
            bound = 30.0 if f.name.endswith("_deg") else 10.0
            # Stiffness and damping must not be negative: a negative damping makes the implicit
            # integrator's effective mass matrix singular.
            low = 0.0 if f.name.endswith(("_kp", "_kd")) or f.name == "min_swing_s" else -bound
            check_range(f.name, getattr(self, f.name), low, bound)


def reference_offset(gains: TrackingGains, joint: str) -> reference.FourierCurve:
    """The person's own reference angle of `joint` (hip, knee or ankle) less the normative one,
    degrees, as a function of the phase s:

        d(s) = mean + cos1 cos(2 pi s) + sin1 sin(2 pi s) + cos2 cos(4 pi s) + sin2 sin(4 pi s)

    from the gains' `{joint}_ref_{term}_deg` fields (module docstring)."""
    term = {t: getattr(gains, f"{joint}_ref_{t}_deg") for t in REFERENCE_TERMS}
    return reference.FourierCurve(
        term["mean"],
        np.array([term["cos1"], term["cos2"]]),
        np.array([term["sin1"], term["sin2"]]),
    )


class TrackingPerson:
    """Route (a): phase-based tracking of normative joint angles; see the module docstring."""

    def __init__(
        self,
        mass_kg: float,
        thigh_m: float,
        shank_m: float,
        leg_length_m: float,
        stride_time_s: float,
        adapt_strides: float,
        tick_s: float,
        gains: TrackingGains | None = None,
        target_speed_mps: float = BELT_SPEED_MPS,
        reflex_unloading: float = 0.5,
        activation_s: float = 0.0,
        belt_gain: float = 0.0,
        motor_noise: float = 0.0,
        rng: np.random.Generator | None = None,
    ) -> None:
        self.gains = gains or TrackingGains()
        check_range("activation_s", activation_s, 0.0, MAX_ACTIVATION_S)
        self.belt_gain = check_range("belt_gain", belt_gain, 0.0, MAX_BELT_GAIN)
        check_range("motor_noise", motor_noise, 0.0, MAX_MOTOR_NOISE)
        if motor_noise and rng is None:
            raise ConfigError("motor_noise needs the person's random generator (rng)")
        # The fraction of the way a first-order lag of time constant activation_s moves in a tick.
        self._follow = 1.0 if activation_s == 0.0 else -math.expm1(-tick_s / activation_s)
        self._drive = np.zeros(len(SIDES))
        self._noise = np.zeros(6)
        # Segment lengths for the planar kinematics of foot placement.
        self._thigh_len = thigh_m
        self._shank_len = shank_m
        self.mass = mass_kg
        self.nominal_stride = stride_time_s
        self.adapt_rate = 1.0 / adapt_strides
        self.reflex_unloading = check_range("reflex_unloading", reflex_unloading, 0.0, 1.0)
        self.target_speed = target_speed_mps
        stiff = mass_kg * GRAVITY * leg_length_m
        self._k = stiff
        self._b = stiff * math.sqrt(leg_length_m / GRAVITY)
        n = PHASE_BINS
        g = self.gains
        curves = {}
        for joint, normative in (
            ("hip", reference.HIP),
            ("knee", reference.KNEE),
            ("ankle", reference.ANKLE),
        ):
            offset = reference_offset(g, joint)
            curves[joint] = normative.table(n) + offset.table(n)
            # The ankle's laws track no reference rate: its swing holds the foot's pitch.
            if joint != "ankle":
                curves[joint + "_d"] = normative.table(n, derivative=True) + offset.table(
                    n, derivative=True
                )
        foot = curves["hip"] - curves["knee"] + curves["ankle"]
        self._tables = DEG * np.array(
            [curves[name] for name in ("hip", "hip_d", "knee", "knee_d", "ankle")] + [foot]
        )
        k, b = self._k, self._b
        self._gains = np.array(
            [
                g.torso_kp * k,
                g.torso_kd * b,
                g.torso_lean_deg * DEG,
                g.swing_hip_kp * k,
                g.swing_hip_kd * b,
                g.swing_knee_kp * k,
                g.swing_knee_kd * b,
                g.swing_ankle_kp * k,
                g.swing_ankle_kd * b,
                g.stance_knee_kp * k,
                g.stance_knee_kd * b,
                g.stance_ankle_kp * k,
                g.stance_ankle_kd * b,
                g.swing_thigh_offset_deg * DEG,
                g.foot_cd,
                g.foot_cv,
                self.target_speed,
                self.reflex_unloading,
                thigh_m,
                shank_m,
            ]
        )
        # Plantarflexor moment is negative in the model's ankle convention (dorsiflexion +).
        self._moment = -np.maximum(reference.ANKLE_MOMENT_NM_PER_KG.table(n), 0.0) * mass_kg
        # The ankle feedforward of each leg (rows right, left), adapted at its heel strikes,
        # and the device's torque summed and counted per phase bin since then.
        self._ff = np.array([self._moment, self._moment])
        self._exo_sum = np.zeros((len(SIDES), n))
        self._exo_count = np.zeros((len(SIDES), n))
        self.attach(np.zeros(6), np.zeros((6, 10)))
        self.reset(0.0)
        # One tick compiles the kernels, or loads them from numba's cache, here rather than
        # inside a walk's first, timed tick; `reset` then clears what it left.
        self._rng: np.random.Generator | None = None
        self.control(0.0, np.zeros(9), np.zeros(9), (0.0, 0.0), [], (0.0, 0.0))
        self._exo_count[:] = 0.0
        self.reset(0.0)
        # An Ornstein-Uhlenbeck torque of SD motor_noise * M g L on each joint, stepped once a
        # tick; set after the warm-up tick, which must draw nothing.
        keep = math.exp(-tick_s / MOTOR_NOISE_TAU_S)
        self._noise_keep = keep
        self._noise_kick = motor_noise * stiff * math.sqrt(1.0 - keep * keep)
        self._rng = rng if motor_noise else None

    def reset(self, time: float) -> None:
        self.stance = {"r": True, "l": True}
        self._drive[:] = 0.0
        self._noise[:] = 0.0
        self._last_time = time
        self.last_hs = {"r": time, "l": time - 0.5 * self.nominal_stride}
        self.last_to = dict.fromkeys(SIDES, time - 0.5 * self.nominal_stride)
        self._unloaded = dict.fromkeys(SIDES, False)
        # The person's own gait clock runs at its preferred stride time. Following the measured
        # stride time instead was a slow positive feedback (a long stride slows the references,
        # which lengthens the next stride) that ended in falls after tens of seconds.
        self.stride_time = self.nominal_stride
        self._speed = self.target_speed
        self._behind = 0.0
        self._start = time

    def attach(self, ctrl: np.ndarray, biasprm: np.ndarray) -> None:
        self._out_ctrl = ctrl
        self._out_bias = biasprm

    @property
    def trunk_lean_rad(self) -> float:
        return self.gains.torso_lean_deg * DEG

    def fibre_power(self) -> None:
        return None

    def phase(self, side: str, time: float) -> float:
        """Time since the leg's heel strike over the preferred stride time, clamped below 1."""
        return min((time - self.last_hs[side]) / self.stride_time, 0.999)

    def reference_phase(self, side: str, time: float) -> float:
        """The phase at which the leg's normative references are read (see REFERENCE_TOE_OFF)."""
        other = "l" if side == "r" else "r"
        return reference_phase_of(
            self.stance[side],
            self.last_hs[side],
            self.last_hs[other],
            self.last_to[side],
            time,
            self.stride_time,
        )

    def push_scale(self, time: float) -> float:
        """The push-off feedforward's factor on the normative moment at `time`:

            push_off * (1 + speed_push_gain * (v_target - v) + startup_push * max(1 - t / T, 0)
                        + clip(belt_gain * d, -E, L))

        with v the stride-averaged speed, t the time since `reset`, T = `STARTUP_S`, d the
        distance behind the person's place on the belt (`behind_m`, negative ahead of it),
        L = `BELT_PUSH_LIMIT` and E = `BELT_EASE_LIMIT`.
        """
        g = self.gains
        startup = g.startup_push * max(1.0 - (time - self._start) / STARTUP_S, 0.0)
        belt = min(max(self.belt_gain * self._behind, -BELT_EASE_LIMIT), BELT_PUSH_LIMIT)
        speed = g.speed_push_gain * (self.target_speed - self._speed)
        return g.push_off * (1.0 + speed + startup + belt)

    @property
    def behind_m(self) -> float:
        """How far the person has fallen behind its place on the belt, m (ahead: negative):
        the integral of the target less the stride-averaged speed since the start-up ended."""
        return self._behind

    def _heel_strike(self, side: str, time: float) -> None:
        self.last_hs[side] = time
        self.stance[side] = True
        self._adapt(side)

    def _adapt(self, side: str) -> None:
        """Move the ankle feedforward towards the normative moment less the device's torque:
        at once where the device helped less in the last stride, else by `adapt_rate`."""
        leg = SIDES.index(side)
        count = self._exo_count[leg]
        seen = count > 0
        exo = np.zeros(PHASE_BINS)
        exo[seen] = self._exo_sum[leg][seen] / count[seen]
        # With the reflex's share, the person's ankle moment plus the device's stays normative
        # once adapted.
        target = np.minimum(self._moment - (1.0 - self.reflex_unloading) * exo, 0.0)
        ff = self._ff[leg]
        # Plantarflexor moments are negative: a target below the feedforward is help withdrawn.
        self._ff[leg] = np.where(target < ff, target, ff + self.adapt_rate * (target - ff))
        self._exo_sum[leg] = 0.0
        count[:] = 0.0

    def control(
        self,
        time: float,
        qpos_now: np.ndarray,
        qvel_now: np.ndarray,
        grf: tuple[float, float],
        events: list[GaitEvent],
        exo_torque: tuple[float, float],
    ) -> None:
        g = self.gains
        for event in events:
            side = event.side
            self._unloaded[side] = event.kind == "toe_off"
            if event.kind == "heel_strike" and not self.stance[side]:
                leg = SIDES.index(side)
                swing_time = time - self.last_to[side]
                ahead = self._ankle_x(leg, qpos_now) > self._ankle_x(1 - leg, qpos_now)
                if ahead and swing_time > g.min_swing_s:
                    self._heel_strike(side, time)
        # A stance foot that has left the floor starts its swing once the other leg carries the
        # body, and not in the first MIN_STANCE of its stance. A toe off is kept until then
        # rather than dropped: when it came just before the other heel strike, dropping it left
        # the leg on stance control in the air, with no step.
        stance, unloaded = self.stance, self._unloaded
        settled = MIN_STANCE * self.stride_time
        hs, to = self.last_hs, self.last_to
        # Right, then left: once one leg swings, the other carries the body and stays in stance
        # this tick.
        for side, other in (("r", "l"), ("l", "r")):
            if unloaded[side] and stance[side] and stance[other] and time - hs[side] > settled:
                stance[side] = False
                to[side] = time
        # Stride-averaged walking speed for the push-off term (first-order, ~1 stride).
        dt = time - self._last_time
        self._last_time = time
        self._speed += (float(qvel_now[0]) - self._speed) * min(1.0, dt / self.stride_time)
        # The place on the belt is taken once the start-up's push has faded.
        if time - self._start > STARTUP_S:
            self._behind += (self.target_speed - self._speed) * dt
        _track(
            time,
            stance["r"],
            stance["l"],
            hs["r"],
            hs["l"],
            to["r"],
            to["l"],
            self.stride_time,
            self.push_scale(time),
            exo_torque[0],
            exo_torque[1],
            grf[0],
            grf[1],
            qpos_now,
            qvel_now,
            self._tables,
            self._ff,
            self._exo_sum,
            self._exo_count,
            self._gains,
            self._out_ctrl,
            self._out_bias,
            self._drive,
            self._follow,
        )
        # From the end of the start-up: the first steps from the start pose are the model's own
        # transient, not a person's gait, and with the noise on them subjects 1, 4 and 5 fell
        # within 8 s, where none fell once walking (2026-12-25, experiments/landscapes/README.md).
        if self._rng is not None and time - self._start >= STARTUP_S:
            noise = self._noise
            noise *= self._noise_keep
            noise += self._noise_kick * self._rng.standard_normal(6)
            # The person's own torque (MuJoCo adds ctrl to its bias), so the metabolic model
            # charges its work.
            self._out_ctrl[:6] += noise

    def _ankle_x(self, leg: int, qpos: np.ndarray) -> float:
        """Horizontal position of leg's (0 right, 1 left) ankle, from planar kinematics."""
        return ankle_x(qpos, leg, self._thigh_len, self._shank_len)
