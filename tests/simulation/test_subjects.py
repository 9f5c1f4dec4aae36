"""The subject population: reproducible per number, with the seed's spread."""

import numpy as np
import pytest

from bilo.errors import ConfigError
from sim.subjects import HEIGHT_M, MASS_KG, SNR, TAU_S, subject


def test_subject_is_reproducible_and_distinct() -> None:
    assert subject(3) == subject(3)
    assert subject(3) != subject(4)


def test_population_has_the_seeds_spread() -> None:
    people = [subject(n) for n in range(3000)]
    mass = np.array([p.body.mass_kg for p in people])
    height = np.array([p.body.height_m for p in people])
    tau = np.array([p.tau_s for p in people])
    # Truncation at 2.5 SD shrinks the SD by about 3%.
    assert mass.mean() == pytest.approx(MASS_KG[0], abs=0.4)
    assert mass.std() == pytest.approx(MASS_KG[1], rel=0.08)
    assert height.mean() == pytest.approx(HEIGHT_M[0], abs=0.006)
    assert height.std() == pytest.approx(HEIGHT_M[1], rel=0.08)
    assert tau.mean() == pytest.approx(TAU_S[0], abs=1.0)
    snr = np.array([p.snr for p in people])
    assert snr.mean() == pytest.approx(SNR[0], abs=0.03)
    assert snr.min() >= SNR[0] - 2.5 * SNR[1] - 1e-9
    assert mass.min() >= MASS_KG[0] - 2.5 * MASS_KG[1] - 1e-9


def test_negative_subject_is_a_config_error() -> None:
    with pytest.raises(ConfigError, match="subject"):
        subject(-1)
