"""Normative sagittal joint kinematics and the ankle moment of level walking, as Fourier series.

Key points (percent of the stride from heel strike, degrees or N m/kg) are read from the
ensemble averages for natural cadence in D. A. Winter, *The Biomechanics and Motor Control of
Human Gait: Normal, Elderly and Pathological*, 2nd ed. (University of Waterloo Press, 1991),
Figs. 3.18-3.22 and 4.7, to within about 2 degrees; `FourierCurve` fits `HARMONICS` terms to
them, which smooths the reading and makes the curves periodic in the phase.
"""

from dataclasses import dataclass

import numpy as np

HARMONICS = 6

# Hip flexion (+), knee flexion (+), ankle dorsiflexion (+), degrees.
HIP_DEG = [
    (0, 30),
    (10, 27),
    (20, 19),
    (30, 10),
    (40, 0),
    (50, -8),
    (55, -10),
    (60, -6),
    (65, 2),
    (70, 12),
    (75, 21),
    (80, 27),
    (85, 31),
    (90, 32),
    (95, 31),
]
KNEE_DEG = [
    (0, 5),
    (5, 12),
    (10, 17),
    (15, 19),
    (20, 17),
    (30, 10),
    (40, 6),
    (45, 7),
    (50, 11),
    (55, 20),
    (60, 35),
    (65, 50),
    (70, 60),
    (73, 62),
    (80, 55),
    (85, 42),
    (90, 25),
    (95, 10),
]
ANKLE_DEG = [
    (0, 0),
    (5, -5),
    (10, -3),
    (20, 3),
    (30, 7),
    (40, 10),
    (45, 11),
    (50, 8),
    (55, 0),
    (60, -12),
    (63, -16),
    (66, -16),
    (70, -10),
    (75, -4),
    (80, 0),
    (90, 1),
]
# Net ankle moment, plantarflexor positive, N m/kg (Winter 1991 Fig. 4.7); zero in swing.
ANKLE_MOMENT = [
    (0, -0.05),
    (5, -0.15),
    (10, 0.0),
    (20, 0.35),
    (30, 0.75),
    (40, 1.1),
    (45, 1.35),
    (50, 1.52),
    (53, 1.55),
    (56, 1.35),
    (60, 0.7),
    (63, 0.2),
    (66, 0.0),
    (80, 0.0),
    (95, 0.0),
]


@dataclass(frozen=True)
class FourierCurve:
    """A periodic function of the phase s (one stride = 1) as a truncated Fourier series."""

    mean: float
    cos: np.ndarray
    sin: np.ndarray

    @classmethod
    def fit(cls, points: list[tuple[float, float]], harmonics: int = HARMONICS) -> "FourierCurve":
        """Least-squares fit to key points (percent of stride, value), linearly interpolated."""
        pct = np.array([p for p, _ in points] + [100.0 + points[0][0]])
        val = np.array([v for _, v in points] + [points[0][1]])
        s = np.linspace(0.0, 1.0, 400, endpoint=False)
        y = np.interp(s * 100.0, pct, val)
        k = np.arange(1, harmonics + 1)
        basis = np.hstack(
            [
                np.ones((s.size, 1)),
                np.cos(2 * np.pi * np.outer(s, k)),
                np.sin(2 * np.pi * np.outer(s, k)),
            ]
        )
        coef, *_ = np.linalg.lstsq(basis, y, rcond=None)
        return cls(float(coef[0]), coef[1 : harmonics + 1], coef[harmonics + 1 :])

    def __call__(self, s: float) -> float:
        k = np.arange(1, self.cos.size + 1) * (2 * np.pi * s)
        return float(self.mean + self.cos @ np.cos(k) + self.sin @ np.sin(k))

    def table(self, samples: int, derivative: bool = False) -> np.ndarray:
        """The curve (or its derivative d/ds) at `samples` equally spaced phases in [0, 1).

        The controller looks curves up in such tables: a Fourier sum per control tick would
        cost more than the physics step.
        """
        s = np.arange(samples) / samples
        n = np.arange(1, self.cos.size + 1)
        arg = 2 * np.pi * np.outer(s, n)
        if derivative:
            w = 2 * np.pi * n
            return np.cos(arg) @ (w * self.sin) - np.sin(arg) @ (w * self.cos)
        return self.mean + np.cos(arg) @ self.cos + np.sin(arg) @ self.sin


HIP = FourierCurve.fit(HIP_DEG)
KNEE = FourierCurve.fit(KNEE_DEG)
ANKLE = FourierCurve.fit(ANKLE_DEG)
ANKLE_MOMENT_NM_PER_KG = FourierCurve.fit(ANKLE_MOMENT)
