"""The normative curves reproduce Winter's key points and are periodic."""

import numpy as np
import pytest

from sim import reference


@pytest.mark.parametrize(
    "curve, points",
    [
        (reference.HIP, reference.HIP_DEG),
        (reference.KNEE, reference.KNEE_DEG),
        (reference.ANKLE, reference.ANKLE_DEG),
    ],
)
def test_fit_passes_near_the_key_points(curve: reference.FourierCurve, points: list) -> None:
    errors = [abs(curve(p / 100.0) - v) for p, v in points]
    assert max(errors) < 3.5


def test_table_matches_the_series_and_its_derivative() -> None:
    table = reference.KNEE.table(1000)
    slope = reference.KNEE.table(1000, derivative=True)
    assert table[250] == pytest.approx(reference.KNEE(0.25))
    numeric = np.gradient(table, 1.0 / 1000)
    assert np.max(np.abs(numeric[5:-5] - slope[5:-5])) < 0.5
    assert reference.HIP(0.0) == pytest.approx(reference.HIP(1.0))


def test_push_off_peaks_late_in_stance() -> None:
    moment = reference.ANKLE_MOMENT_NM_PER_KG.table(100)
    assert 48 <= int(np.argmax(moment)) <= 55
    assert moment.max() == pytest.approx(1.55, abs=0.1)
