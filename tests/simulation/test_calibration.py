"""Per-subject calibrations: the search's cost, where a walk finds its gains, `bilo calibrate`."""

import json
import math
import warnings
from dataclasses import replace
from pathlib import Path

import pytest

from bilo.cli import main
from bilo.errors import ConfigError
from sim import calibration, landscape
from sim.calibrate import (
    ACCEPTED,
    CALIBRATED,
    CalibrationConfig,
    calibrate,
    effort_cost,
    fall_cost,
    gains_of,
    miss_cost,
    regularization,
)
from sim.calibration import Calibration
from sim.landscape import LandscapeConfig
from sim.person import TrackingGains
from sim.provenance import CacheWarning
from sim.subjects import subject
from sim.walker import Walker

INSIDE = {
    "speed_mps": 1.2,
    "stride_time_s": 1.1,
    "toe_off_fraction": 0.6,
    "peak_ankle_moment_nm_per_kg": 1.5,
    "peak_ankle_power_w_per_kg": 3.0,
}
# A subject with no shipped calibration.
UNCALIBRATED = 40


def test_miss_cost_is_zero_inside_the_targets_and_squared_outside() -> None:
    assert miss_cost(INSIDE) == 0.0
    # 0.002 below toe off's 0.583, at 0.001 a unit: 4; 0.01 m/s above 1.22, at 0.01: 1.
    off = {**INSIDE, "toe_off_fraction": 0.581, "speed_mps": 1.23}
    assert miss_cost(off) == pytest.approx(5.0)
    assert miss_cost({**INSIDE, "peak_ankle_power_w_per_kg": math.nan}) == 100.0


def test_fall_and_regularization_costs() -> None:
    walks = [{"fell": True, "fraction_walked": 0.5}, {"fell": False, "fraction_walked": 1.0}]
    assert fall_cost(walks) == pytest.approx(70.0)
    assert regularization((1.0,) * 5) == 0.0
    assert regularization((1.1, 0.9, 1.0, 1.0, 1.0)) == pytest.approx(0.1)


def test_effort_cost_is_net_power_per_metre_taken_to_the_belts_speed() -> None:
    # 10 per W/kg: 4 W/kg at 1.2 m/s costs 40; the same power at 1.0 m/s is 4.8 W/kg at 1.2.
    assert effort_cost({"metabolic_net_w_per_kg": 4.0, "speed_mps": 1.2}) == pytest.approx(40.0)
    assert effort_cost({"metabolic_net_w_per_kg": 4.0, "speed_mps": 1.0}) == pytest.approx(48.0)
    # A walk that fell has no figures: its fall costs, not its effort.
    assert effort_cost({}) == 0.0
    assert effort_cost({"metabolic_net_w_per_kg": 4.0, "speed_mps": 0.0}) == 0.0


def test_gains_of_scales_only_the_calibrated_gains() -> None:
    shared = TrackingGains()
    gains = gains_of((1.1, 1.0, 0.9, 1.0, 1.0))
    assert gains.stance_knee_kp == pytest.approx(1.1 * shared.stance_knee_kp)
    assert gains.torso_lean_deg == pytest.approx(0.9 * shared.torso_lean_deg)
    assert (
        replace(gains, stance_knee_kp=shared.stance_knee_kp, torso_lean_deg=shared.torso_lean_deg)
        == shared
    )
    with pytest.raises(ConfigError, match="factor of push_off must be in"):
        gains_of((1.0, 1.0, 1.0, 1.5, 1.0))
    with pytest.raises(ValueError, match="expected 5"):
        gains_of((1.0,))


def test_subjects_0_to_15_ship_calibrations_of_the_present_code_within_their_targets() -> None:
    """Fails after a change to the physics or the search: run experiments/calibration/ship.py."""
    for number in range(16):
        found = calibration.shipped(number)
        assert found is not None, f"subject {number}: shipped calibration stale or missing"
        # The targets are the accepted ranges narrowed by margins; each miss is small.
        assert miss_cost(found.figures) < 1.0, number
        assert found.cost <= found.start_cost, number
        for name, (low, high) in ACCEPTED.items():
            assert low <= found.figures[name] <= high, (number, name)
        for f in found.factors.values():
            assert 0.8 <= f <= 1.2


def test_a_walker_walks_with_its_subjects_calibration(tmp_path: Path) -> None:
    shipped = calibration.shipped(3)
    assert shipped is not None
    assert Walker(subject(3)).person.gains == shipped.gains  # type: ignore[attr-defined]
    # No calibration: the shared gains, and the shared landscape key.
    assert calibration.gains_for(UNCALIBRATED, tmp_path) == TrackingGains()
    config = LandscapeConfig()
    assert landscape.code_key(config, UNCALIBRATED) == landscape.code_key(config)
    # A cached one is found and used; one under another key is not.
    gains = gains_of((1.05, 1.0, 1.0, 1.0, 1.0))
    cached = Calibration(
        UNCALIBRATED, calibration.key(), dict.fromkeys(CALIBRATED, 1.0), gains, {}, 0, 0, 1, {}
    )
    path = calibration.store(cached, tmp_path)
    assert path == calibration.cached_path(UNCALIBRATED, tmp_path)
    assert calibration.gains_for(UNCALIBRATED, tmp_path) == gains
    calibration.store(replace(cached, key="0" * 16), tmp_path)
    assert calibration.find(UNCALIBRATED, tmp_path) == cached
    # A cached file that cannot be read is none, said, and the shared gains walk.
    path.write_text('{"subject": 60, "gains"')
    with pytest.warns(CacheWarning, match="cannot read the cached file"):
        assert calibration.gains_for(UNCALIBRATED, tmp_path) == TrackingGains()
    # Nor can one be stored where the cache is a file: said, and nothing is raised.
    with pytest.warns(CacheWarning, match="cannot cache"):
        assert calibration.store(cached, path) is None


def test_a_stale_shipped_calibration_walks_the_shared_gains_with_a_warning(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert calibration.gains_for(3, tmp_path) == calibration.shipped(3).gains
        assert calibration.gains_for(UNCALIBRATED, tmp_path) == TrackingGains()
    # As after an edit of a physics source, before the files are re-keyed.
    monkeypatch.setattr(calibration, "key", lambda: "0" * 16)
    with pytest.warns(calibration.StaleCalibrationWarning, match="subject 3's shipped calibration"):
        assert calibration.gains_for(3, tmp_path) == TrackingGains()
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert calibration.gains_for(UNCALIBRATED, tmp_path) == TrackingGains()


def test_a_calibrated_subjects_landscape_key_holds_its_gains() -> None:
    config = LandscapeConfig()
    moved = [n for n in range(16) if calibration.gains_for(n) != TrackingGains()]
    assert moved, "no subject of 0-15 has gains of its own"
    assert landscape.code_key(config, moved[0]) != landscape.code_key(config)
    # The reflex person has no calibration.
    reflex = LandscapeConfig(person="reflex")
    assert landscape.code_key(reflex, moved[0]) == landscape.code_key(reflex)


@pytest.fixture(scope="module")
def tiny_search() -> CalibrationConfig:
    return CalibrationConfig(evaluations=9, warmup_s=5.0, measure_s=10.0, assisted_s=5.0)


def test_the_search_is_deterministic_and_never_worse_than_the_shared_gains(
    tiny_search: CalibrationConfig,
) -> None:
    first = calibrate(6, tiny_search)
    assert first.evaluations == 9
    assert first.cost <= first.start_cost
    assert first == calibrate(6, tiny_search)
    assert first.gains == gains_of(tuple(first.factors[n] for n in CALIBRATED))


def test_bilo_calibrate_reports_shipped_then_computes_and_caches(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(["calibrate", "--subject", "3", "--json", "--quiet"]) == 0
    shipped = json.loads(capsys.readouterr().out)
    assert shipped["source"] == "shipped"
    assert shipped["outside_accepted"] == []
    assert main(["calibrate", "--subject", "3", "--quiet"]) == 0
    summary = capsys.readouterr().out
    assert "subject 3: calibration shipped with the package" in summary
    assert "every figure within its accepted range" in summary
    monkeypatch.setenv("BILO_CACHE_DIR", str(tmp_path))
    argv = ["calibrate", "--subject", str(UNCALIBRATED), "--evaluations", "1", "--json", "--quiet"]
    assert main(argv) == 0
    computed = json.loads(capsys.readouterr().out)
    assert computed["source"] == "computed"
    assert computed["evaluations"] == 1
    assert computed["factors"] == dict.fromkeys(CALIBRATED, 1.0)
    assert Path(computed["path"]).is_file()
    assert main(argv) == 0
    assert json.loads(capsys.readouterr().out)["source"] == "cached"


def test_bilo_calibrate_rejects_bad_input(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["calibrate", "--subject", "-1", "--quiet"]) == 2
    assert "subject" in capsys.readouterr().err
    assert main(["calibrate", "--evaluations", "0", "--quiet"]) == 2
    assert "evaluations must be" in capsys.readouterr().err
