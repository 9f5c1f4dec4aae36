"""Static force of a McKibben pneumatic artificial muscle from pressure and contraction.

The braided-sleeve model of Chou and Hannaford (C.-P. Chou and B. Hannaford, "Measurement and
modeling of McKibben pneumatic artificial muscles", IEEE Trans. Robot. Autom. 12(1):90-102,
1996, their ideal-cylinder model, written in the form of B. Tondu and P. Lopez, "Modeling and
control of McKibben artificial muscle robot actuators", IEEE Control Syst. Mag. 20(2):15-38,
2000, with their end-effect factor k = 1):

    F_ideal = pi r0^2 P [a (1 - eps)^2 - b],   a = 3 / tan^2(theta0),   b = 1 / sin^2(theta0)

with P the gauge pressure, eps = (L0 - L) / L0 the contraction of the muscle from its rest length
L0, r0 and theta0 the sleeve's radius and braid angle at rest. The ideal model's free (zero-force)
contraction, 1 - sqrt(b / a), does not depend on pressure; real muscles contract further the
higher the pressure because the rubber bladder resists its own expansion (Chou and Hannaford's
measurements; Klute and Hannaford 2000, J. Dyn. Syst. Meas. Control 122:386-388, who model the
bladder's elastic energy). We keep that effect to first order, a bladder force linear in the
contraction and expressed as an equivalent pressure E_b over the same section:

    F = pi r0^2 [P (a (1 - eps)^2 - b) - E_b eps]

The tension is max(F, 0): a muscle shorter than its free length at P hangs slack and never
pushes. Force-velocity effects and hysteresis (braid friction) are left out.
"""

import math
from dataclasses import dataclass, field

from bilo.validation import check_range


@dataclass(frozen=True)
class McKibben:
    """One muscle's geometry and bladder.

    Attributes:
        rest_length_m: L0, the length at zero contraction (m).
        radius_m: r0, the sleeve's radius at rest (m).
        braid_angle_deg: theta0, the braid's angle to the muscle's axis at rest.
        bladder_pa: E_b, the bladder's elastic resistance per unit contraction, as a pressure.
    """

    rest_length_m: float
    radius_m: float
    braid_angle_deg: float = 20.0
    bladder_pa: float = 8.0e6
    # Derived once: the walker evaluates the force every control tick.
    area_m2: float = field(init=False, repr=False)
    a: float = field(init=False, repr=False)
    b: float = field(init=False, repr=False)

    def __post_init__(self) -> None:
        check_range("rest_length_m", self.rest_length_m, 0.05, 1.0)
        check_range("radius_m", self.radius_m, 0.001, 0.05)
        check_range("braid_angle_deg", self.braid_angle_deg, 10.0, 40.0)
        check_range("bladder_pa", self.bladder_pa, 0.0, 1.0e8)
        angle = math.radians(self.braid_angle_deg)
        object.__setattr__(self, "area_m2", math.pi * self.radius_m**2)
        object.__setattr__(self, "a", 3.0 / math.tan(angle) ** 2)
        object.__setattr__(self, "b", 1.0 / math.sin(angle) ** 2)

    def force(self, pressure_pa: float, contraction: float) -> float:
        """The model's force F (N), negative where the real muscle would be slack."""
        return self.force_and_stiffness(pressure_pa, contraction)[0]

    def tension(self, pressure_pa: float, contraction: float) -> float:
        """Tension along the muscle (N), zero when slack."""
        return max(self.force(pressure_pa, contraction), 0.0)

    def stiffness(self, pressure_pa: float, contraction: float) -> float:
        """-dF/d(eps) (N per unit contraction): how fast the force falls as the muscle shortens."""
        return self.force_and_stiffness(pressure_pa, contraction)[1]

    def force_and_stiffness(self, pressure_pa: float, contraction: float) -> tuple[float, float]:
        """`force` and `stiffness` together."""
        stretch = 1.0 - contraction
        pa = pressure_pa * self.a
        bladder = self.bladder_pa
        area = self.area_m2
        return (
            area * (pa * stretch * stretch - pressure_pa * self.b - bladder * contraction),
            area * (2.0 * pa * stretch + bladder),
        )

    def free_contraction(self, pressure_pa: float) -> float:
        """The contraction at which F = 0 for this pressure (the muscle's unloaded length)."""
        if pressure_pa <= 0.0:
            return 0.0
        a, b = self.a, self.b
        # P a e^2 - (2 P a + E_b) e + P (a - b) = 0, the root below 1.
        q = 2.0 * pressure_pa * a + self.bladder_pa
        disc = q * q - 4.0 * pressure_pa * a * pressure_pa * (a - b)
        return (q - math.sqrt(disc)) / (2.0 * pressure_pa * a)
