"""The simulated subject population, drawn reproducibly from the subject number.

Body size follows the seed's eight subjects (72.2 +- 5.3 kg, 179.4 +- 7.7 cm; Koller et al. 2016)
and the metabolic time constant their 47.8 +- 12.4 s; the breath-by-breath signal-to-noise ratio
is about 4 in the seed (gross unpowered walking cost over the noise SD; one subject near 2 was
excluded), drawn here as 4.0 +- 0.4 (the spread is ours). Draws are truncated at 2.5 standard
deviations so that no subject leaves the range the controller was tuned for. Subject N is the same
person in every release that keeps `POPULATION_VERSION`.
"""

from dataclasses import dataclass

import numpy as np

from bilo.validation import check_int, check_range
from sim.body import Anthropometry

POPULATION_VERSION = 1
MASS_KG = (72.2, 5.3)
HEIGHT_M = (1.794, 0.077)
TAU_S = (47.8, 12.4)
# Stride-by-stride adaptation of the person's ankle feedforward to a device, in strides: people
# reach a new steady gait within some tens of strides when a device is switched on (Gordon and
# Ferris 2007, J Biomech 40:2636-2644, report adaptation over 2 x 30 min sessions, the first ten
# minutes dominant); the spread is ours.
ADAPT_STRIDES = (20.0, 5.0)
SNR = (4.0, 0.4)
TRUNCATE_SD = 2.5
# Lowest 32 bits of a fixed tag, so that the population's stream differs from any other use of N.
_STREAM_TAG = 0xB110_0003


@dataclass(frozen=True)
class Subject:
    """One simulated person."""

    number: int
    body: Anthropometry
    tau_s: float
    adapt_strides: float
    snr: float

    def __post_init__(self) -> None:
        check_int("subject", self.number, 0)
        check_range("tau_s", self.tau_s, 0.0, low_open=True)
        check_range("adapt_strides", self.adapt_strides, 1.0)
        check_range("snr", self.snr, 0.0, low_open=True)


def _truncated_normal(rng: np.random.Generator, mean: float, sd: float) -> float:
    return float(mean + sd * np.clip(rng.standard_normal(), -TRUNCATE_SD, TRUNCATE_SD))


def subject(number: int) -> Subject:
    """Return subject `number` (0, 1, 2, ...)."""
    check_int("subject", number, 0)
    rng = np.random.default_rng([_STREAM_TAG, POPULATION_VERSION, number])
    height = _truncated_normal(rng, *HEIGHT_M)
    mass = _truncated_normal(rng, *MASS_KG)
    tau = _truncated_normal(rng, *TAU_S)
    adapt = _truncated_normal(rng, *ADAPT_STRIDES)
    # Drawn last, so that adding it left every earlier draw (and so every body) as it was.
    snr = _truncated_normal(rng, *SNR)
    return Subject(number, Anthropometry(height, mass), tau, adapt, snr)
