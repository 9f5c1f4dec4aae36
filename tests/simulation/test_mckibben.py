"""The McKibben muscle's static force against Chou and Hannaford's equation, worked by hand."""

import math

import pytest

from sim.mckibben import McKibben

# theta0 = 20 deg: tan^2 = 0.132474, sin^2 = 0.116978, so a = 3 / 0.132474 = 22.6459 and
# b = 1 / 0.116978 = 8.5486; r0 = 9 mm: pi r0^2 = 2.54469e-4 m^2.
A, B, AREA = 22.6459, 8.5486, 2.54469e-4


def test_force_contraction_curve_at_600_kpa_matches_the_equation_by_hand() -> None:
    muscle = McKibben(rest_length_m=0.3, radius_m=0.009, braid_angle_deg=20.0, bladder_pa=8.0e6)
    assert muscle.a == pytest.approx(A, rel=1e-5)
    assert muscle.b == pytest.approx(B, rel=1e-5)
    # eps = 0:   600e3 * (22.6459 - 8.5486)                = 8.45838e6 Pa -> 2152.4 N
    # eps = 0.1: 600e3 * (22.6459 * 0.81 - 8.5486) - 0.8e6 = 5.07675e6 Pa -> 1291.9 N
    # eps = 0.2: 600e3 * (22.6459 * 0.64 - 8.5486) - 1.6e6 = 1.96686e6 Pa ->  500.5 N
    for eps, newtons in ((0.0, 2152.4), (0.1, 1291.9), (0.2, 500.5)):
        assert muscle.force(600e3, eps) == pytest.approx(newtons, rel=2e-4)
        assert muscle.tension(600e3, eps) == pytest.approx(newtons, rel=2e-4)
    # The slope: pi r0^2 (2 * 600e3 * a * 0.9 + 8e6) at eps = 0.1.
    assert muscle.stiffness(600e3, 0.1) == pytest.approx(AREA * (1.2e6 * A * 0.9 + 8e6), rel=1e-4)


def test_without_bladder_it_is_the_ideal_braid_whose_free_contraction_is_pressure_free() -> None:
    ideal = McKibben(rest_length_m=0.3, radius_m=0.009, braid_angle_deg=20.0, bladder_pa=0.0)
    # Chou and Hannaford's maximum contraction 1 - sqrt(b / a) = 1 - sqrt(0.37749) = 0.3856.
    for pressure in (150e3, 600e3):
        assert ideal.free_contraction(pressure) == pytest.approx(0.3856, abs=1e-4)
    assert ideal.force(300e3, 0.0) == pytest.approx(AREA * 300e3 * (A - B), rel=1e-4)


def test_zero_force_when_slack_and_never_pushing() -> None:
    muscle = McKibben(rest_length_m=0.3, radius_m=0.009)
    for pressure in (0.0, 150e3, 600e3):
        free = muscle.free_contraction(pressure)
        assert muscle.force(pressure, free) == pytest.approx(0.0, abs=1e-6)
        for eps in (free + 0.001, free + 0.05, 0.6, 0.95):
            assert muscle.force(pressure, eps) < 0.0
            assert muscle.tension(pressure, eps) == 0.0
        if free > 0.001:
            assert muscle.tension(pressure, free - 0.001) > 0.0
    # The bladder makes a higher pressure pull the muscle shorter: what lets 150 kPa be slack
    # where 600 kPa pulls.
    assert muscle.free_contraction(150e3) == pytest.approx(0.1480, abs=1e-4)
    assert muscle.free_contraction(600e3) == pytest.approx(0.2683, abs=1e-4)
    assert muscle.tension(150e3, 0.2) == 0.0 and muscle.tension(600e3, 0.2) > 400.0


def test_bad_geometry_is_refused_naming_the_field() -> None:
    with pytest.raises(ValueError, match="radius_m"):
        McKibben(rest_length_m=0.3, radius_m=0.2)
    with pytest.raises(ValueError, match="braid_angle_deg"):
        McKibben(rest_length_m=0.3, radius_m=0.01, braid_angle_deg=55.0)
    assert math.isfinite(McKibben(0.3, 0.01).free_contraction(1e6))
