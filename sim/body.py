"""The walker's body, scaled to one subject from height and body mass.

Segment lengths, masses, centres of mass and radii of gyration come from the anthropometric table
in D. A. Winter, *Biomechanics and Motor Control of Human Movement*, 4th ed. (Wiley, 2009),
Table 4.1 (segment mass / total mass, centre of mass / segment length from the proximal end,
radius of gyration about the centre of mass / segment length) and Fig. 4.1 (segment lengths as
fractions of height H, after Drillis and Contini 1966). The MJCF in `models/walker.xml` holds the
topology; every dimension is overwritten here through `mujoco.MjSpec`.

Joint torque limits are peak isometric moments of healthy young adults (Anderson, Madigan and
Nussbaum 2007, J Biomech 40:3105-3113, their Table 2 male/female means, rounded and expressed per
kilogram of body mass); joint ranges are the sagittal ranges of motion of healthy adults
(Roaas and Andersson 1982, Acta Orthop Scand 53:205-208), slightly widened at the hip for swing.
"""

from dataclasses import dataclass
from importlib import resources

import mujoco
import numpy as np

from bilo.validation import check_range

GRAVITY = 9.81

# Winter (2009) Table 4.1: (mass fraction, COM from proximal end / length, Rg about COM / length).
HAT = (0.678, 0.626, 0.496)  # head-arms-trunk, greater trochanter to glenohumeral joint
THIGH = (0.100, 0.433, 0.323)
SHANK = (0.0465, 0.433, 0.302)
FOOT = (0.0145, 0.50, 0.475)

# Winter (2009) Fig. 4.1: heights of landmarks as fractions of stature H.
HIP_HEIGHT = 0.530
KNEE_HEIGHT = 0.285
ANKLE_HEIGHT = 0.039
SHOULDER_HEIGHT = 0.818
FOOT_LENGTH = 0.152
# The heel's and the metatarsal heads' positions relative to the ankle: the ankle sits about a
# fifth of the foot length ahead of the heel and the metatarsal heads at about three quarters
# (Winter 2009, Fig. 4.1 foot proportions).
HEEL_BEHIND_ANKLE = 0.20 * FOOT_LENGTH
BALL_AHEAD_OF_ANKLE = 0.55 * FOOT_LENGTH
CONTACT_RADIUS = 0.02  # m, a shoe sole's rounded edge

# Peak isometric moments, N m per kg (Anderson et al. 2007): extensor (negative) / flexor side.
TORQUE_LIMITS = {
    "hip": (-3.0, 2.2),  # extension / flexion
    "knee": (-3.2, 1.8),  # extension / flexion (knee flexion is positive, so extension < 0)
    "ankle": (-2.4, 0.6),  # plantarflexion / dorsiflexion
}
# Ranges of motion in degrees (Roaas and Andersson 1982).
JOINT_RANGES = {"hip": (-30.0, 120.0), "knee": (0.0, 140.0), "ankle": (-50.0, 30.0)}

SIDES = ("r", "l")
JOINTS = ("hip", "knee", "ankle")


@dataclass(frozen=True)
class Anthropometry:
    """A subject's body size: stature in metres and mass in kilograms."""

    height_m: float
    mass_kg: float

    def __post_init__(self) -> None:
        check_range("height_m", self.height_m, 1.4, 2.1)
        check_range("mass_kg", self.mass_kg, 40.0, 130.0)

    @property
    def thigh_length(self) -> float:
        return (HIP_HEIGHT - KNEE_HEIGHT) * self.height_m

    @property
    def shank_length(self) -> float:
        return (KNEE_HEIGHT - ANKLE_HEIGHT) * self.height_m

    @property
    def leg_length(self) -> float:
        """Hip joint to floor, m."""
        return HIP_HEIGHT * self.height_m

    @property
    def trunk_length(self) -> float:
        return (SHOULDER_HEIGHT - HIP_HEIGHT) * self.height_m


def _segment(
    body: mujoco.MjsBody, mass: float, length: float, com_from_top: float, gyration: float
) -> None:
    """Set a hanging segment's inertial properties (its proximal end at the body origin)."""
    body.mass = mass
    body.ipos = np.array([0.0, 0.0, -com_from_top * length])
    i_transverse = mass * (gyration * length) ** 2
    # The long-axis inertia does not enter a sagittal model; a tenth keeps the matrix valid.
    body.inertia = np.array([i_transverse, i_transverse, 0.1 * i_transverse])


def build_spec(body_size: Anthropometry) -> mujoco.MjSpec:
    """Return the MJCF spec of `models/walker.xml` scaled to `body_size`."""
    text = resources.files("sim.models").joinpath("walker.xml").read_text()
    spec = mujoco.MjSpec.from_string(text)
    height, mass = body_size.height_m, body_size.mass_kg
    thigh, shank, trunk = body_size.thigh_length, body_size.shank_length, body_size.trunk_length
    ankle_h = ANKLE_HEIGHT * height

    spec.body("pelvis").pos = np.array([0.0, 0.0, body_size.leg_length + 0.005])
    torso = spec.body("torso")
    torso.mass = HAT[0] * mass
    # The table's proximal end for the HAT is the greater trochanter, i.e. the hip joint.
    torso.ipos = np.array([0.0, 0.0, HAT[1] * trunk])
    i_hat = torso.mass * (HAT[2] * trunk) ** 2
    torso.inertia = np.array([i_hat, i_hat, 0.1 * i_hat])
    spec.geom("torso").fromto = np.array([0.0, 0.0, 0.05 * trunk, 0.0, 0.0, trunk])
    spec.geom("head").pos = np.array([0.0, 0.0, trunk + 0.07 * height])
    spec.geom("head").size = np.array([0.055 * height, 0.0, 0.0])
    spec.site("torso_imu").pos = np.array([0.0, 0.0, HAT[1] * trunk])

    heel_x, ball_x = -HEEL_BEHIND_ANKLE * height, BALL_AHEAD_OF_ANKLE * height
    sole_z = -(ankle_h - CONTACT_RADIUS)
    for side in SIDES:
        _segment(spec.body(f"thigh_{side}"), THIGH[0] * mass, thigh, THIGH[1], THIGH[2])
        spec.geom(f"thigh_{side}").fromto = np.array([0.0, 0.0, 0.0, 0.0, 0.0, -thigh])
        spec.body(f"shank_{side}").pos = np.array([0.0, 0.0, -thigh])
        _segment(spec.body(f"shank_{side}"), SHANK[0] * mass, shank, SHANK[1], SHANK[2])
        spec.geom(f"shank_{side}").fromto = np.array([0.0, 0.0, 0.0, 0.0, 0.0, -shank])
        # Exoskeleton attachment (issue 4): shank top-rear and heel back; the 10.1 cm moment arm
        # of the seed's device is set by the heel site's distance behind the ankle axis.
        spec.site(f"exo_shank_{side}").pos = np.array([-0.101, 0.0, -0.1 * shank])
        spec.body(f"foot_{side}").pos = np.array([0.0, 0.0, -shank])
        foot = spec.body(f"foot_{side}")
        foot.mass = FOOT[0] * mass
        foot_len = FOOT_LENGTH * height
        # The foot's COM lies midway between heel and ball, at half the ankle height.
        foot.ipos = np.array([0.5 * (heel_x + ball_x), 0.0, 0.5 * sole_z])
        i_foot = foot.mass * (FOOT[2] * foot_len) ** 2
        foot.inertia = np.array([i_foot, i_foot, 0.1 * i_foot])
        spec.geom(f"foot_{side}").fromto = np.array(
            [heel_x, 0.0, sole_z, ball_x + 0.03, 0.0, sole_z]
        )
        spec.geom(f"heel_{side}").pos = np.array([heel_x, 0.0, sole_z])
        spec.geom(f"toe_{side}").pos = np.array([ball_x, 0.0, sole_z])
        spec.site(f"exo_heel_{side}").pos = np.array([-0.101, 0.0, 0.0])
        for joint in JOINTS:
            spec.joint(f"{joint}_{side}").range = np.array(JOINT_RANGES[joint])
            low, high = TORQUE_LIMITS[joint]
            spec.actuator(f"{joint}_{side}").forcerange = np.array([low * mass, high * mass])
    return spec


def build_model(body_size: Anthropometry) -> mujoco.MjModel:
    """Compile the walker for `body_size`."""
    return build_spec(body_size).compile()


def _add_rigid_mass(
    body: mujoco.MjsBody, mass: float, pos: np.ndarray, inertia: np.ndarray
) -> None:
    """Fix a rigid part (`mass` at `pos` in the body's frame, principal inertia `inertia` along
    the body's axes) onto `body`: the combined mass, centre of mass and full inertia tensor.

    Merged rather than added as a child body: one body fewer per part keeps the physics step
    cheaper, and a welded child would move with the segment anyway.
    """
    own, own_pos = body.mass, np.array(body.ipos)
    total = own + mass
    com = (own * own_pos + mass * pos) / total
    tensor = np.diag(body.inertia) + np.diag(inertia)
    for m, at in ((own, own_pos), (mass, pos)):
        d = at - com
        tensor += m * (d @ d * np.eye(3) - np.outer(d, d))
    body.mass = total
    body.ipos = com
    body.inertia = np.zeros(3)  # MuJoCo takes one of the two forms
    body.fullinertia = np.array(
        [tensor[0, 0], tensor[1, 1], tensor[2, 2], tensor[0, 1], tensor[0, 2], tensor[1, 2]]
    )


def add_exoskeleton(
    spec: mujoco.MjSpec, body_size: Anthropometry, cuff_kg: float, plate_kg: float
) -> None:
    """Add the worn ankle exoskeletons of the seed to `spec` (both legs).

    Per leg, the shank cuff (with the muscle and load cell, `cuff_kg`) merged into the shank and
    the heel plate (`plate_kg`) into the foot, and the muscle's path: a spatial tendon
    `exo_{side}` from `exo_shank_{side}` to `exo_heel_{side}` with a tension-only actuator of the
    same name (force = ctrl + bias * length, in (-inf, 0], set by `sim.exo` each tick).
    """
    height, shank = body_size.height_m, body_size.shank_length
    heel_x = -HEEL_BEHIND_ANKLE * height
    sole_z = -(ANKLE_HEIGHT * height - CONTACT_RADIUS)
    # The cuff, muscle and load cell as a 6 cm deep block behind the upper 60% of the shank,
    # where the muscle runs; the heel plate as a 12 cm plate under the heel.
    cuff_pos = np.array([-0.06, 0.0, -0.4 * shank])
    cuff_inertia = (
        cuff_kg
        / 12.0
        * np.array([0.06**2 + (0.6 * shank) ** 2, 0.06**2 + (0.6 * shank) ** 2, 2 * 0.06**2])
    )
    plate_pos = np.array([0.5 * heel_x, 0.0, 0.5 * sole_z])
    plate_inertia = plate_kg / 12.0 * np.array([0.12**2, 0.12**2, 2 * 0.12**2])
    for side in SIDES:
        _add_rigid_mass(spec.body(f"shank_{side}"), cuff_kg, cuff_pos, cuff_inertia)
        _add_rigid_mass(spec.body(f"foot_{side}"), plate_kg, plate_pos, plate_inertia)
        tendon = spec.add_tendon(name=f"exo_{side}")
        tendon.wrap_site(f"exo_shank_{side}")
        tendon.wrap_site(f"exo_heel_{side}")
        actuator = spec.add_actuator(name=f"exo_{side}", target=f"exo_{side}")
        actuator.trntype = mujoco.mjtTrn.mjTRN_TENDON
        actuator.gaintype = mujoco.mjtGain.mjGAIN_FIXED
        actuator.biastype = mujoco.mjtBias.mjBIAS_AFFINE
        actuator.gainprm[0] = 1.0
        actuator.forcelimited = mujoco.mjtLimited.mjLIMITED_TRUE
        actuator.forcerange = np.array([-1.0e4, 0.0])
