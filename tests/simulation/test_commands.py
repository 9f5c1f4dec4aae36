"""`bilo walk` through the real command line: the keys of interface.md and clean errors."""

import json

import pytest

from bilo.cli import main
from sim.commands import _summarize

KEYS = {
    "subject",
    "p",
    "exo",
    "minutes",
    "fell",
    "speed_mps",
    "stride_time_s",
    "toe_off_fraction",
    "peak_ankle_moment_nm_per_kg",
    "peak_ankle_power_w_per_kg",
    "exo_peak_torque_nm_per_kg",
    "metabolic_gross_w_per_kg",
    "metabolic_net_w_per_kg",
    "physics_steps",
    "steps_per_s",
    "bare_steps_per_s",
    "realtime_factor",
}


def test_walk_json_has_the_interface_keys(capsys: pytest.CaptureFixture[str]) -> None:
    assert (
        main(
            [
                "walk",
                "--subject",
                "2",
                "--p",
                "0.3",
                "--minutes",
                "0.1",
                "--json",
                "--quiet",
                "--assist-fraction",
                "0.3",
            ]
        )
        == 0
    )
    result = json.loads(capsys.readouterr().out)
    assert set(result) >= KEYS
    assert result["exo"] == "powered"
    assert result["p"] == 0.3
    assert result["metabolic_gross_w_per_kg"] > result["metabolic_net_w_per_kg"] > 0


def test_walk_rejects_an_onset_out_of_range(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["walk", "--p", "0.9", "--quiet"]) == 2
    assert "p must be in [0, 0.63]" in capsys.readouterr().err


def test_walk_unpowered_wears_the_device_that_never_pulls(
    capsys: pytest.CaptureFixture[str],
) -> None:
    argv = ["walk", "--subject", "1", "--minutes", "0.1", "--json", "--quiet"]
    assert main([*argv, "--unpowered"]) == 0
    unpowered = json.loads(capsys.readouterr().out)
    assert main([*argv, "--no-exo"]) == 0
    bare = json.loads(capsys.readouterr().out)
    assert unpowered["exo"] == "unpowered" and unpowered["p"] is None
    assert unpowered["exo_peak_torque_nm_per_kg"] == 0.0
    assert not unpowered["fell"]
    # The same subject, but 2 x 2.02 kg heavier on the legs: a different walk.
    assert unpowered["speed_mps"] != bare["speed_mps"]


def test_walk_rejects_a_device_sized_to_nothing(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["walk", "--p", "0.3", "--assist-fraction", "0", "--quiet"]) == 2
    assert "assist_fraction must be in (0, 1]" in capsys.readouterr().err


def test_walk_with_the_reflex_person(capsys: pytest.CaptureFixture[str]) -> None:
    argv = ["walk", "--person", "reflex", "--minutes", "0.05", "--json", "--quiet"]
    assert main(argv) == 0
    result = json.loads(capsys.readouterr().out)
    assert result["person"] == "reflex"
    assert not result["fell"]
    # Its metabolic figure is charged on the muscle fibres, so it differs from the joints', and
    # it has no share by joint.
    assert result["metabolic_net_w_per_kg"] != result["metabolic_raw_rigid_net_w_per_kg"]
    assert result["metabolic_net_by_joint_w_per_kg"] is None
    assert result["joint_work_j_per_kg_per_stride"]["ankle"]["stance_positive"] > 0.0


def test_walk_with_the_person_keeping_its_place_on_the_belt(
    capsys: pytest.CaptureFixture[str],
) -> None:
    argv = ["walk", "--subject", "0", "--minutes", "0.5", "--no-exo", "--json", "--quiet"]
    assert main([*argv, "--belt-gain", "1"]) == 0
    held = json.loads(capsys.readouterr().out)
    assert main(argv) == 0
    own = json.loads(capsys.readouterr().out)
    assert held["belt_gain"] == 1.0 and own["belt_gain"] == 0.0
    # Subject 0 keeps 1.195 m/s at its own pace over 5 minutes, the belt's 1.200 on it.
    assert abs(held["speed_mps"] - 1.2) < abs(own["speed_mps"] - 1.2)
    assert main([*argv, "--belt-gain", "7"]) == 2
    assert "belt_gain must be in [0, 5]" in capsys.readouterr().err
    assert main([*argv, "--belt-gain", "1", "--person", "reflex"]) == 2
    assert "belt_gain is the tracking person's" in capsys.readouterr().err


def test_walk_with_motor_noise(capsys: pytest.CaptureFixture[str]) -> None:
    argv = ["walk", "--subject", "0", "--minutes", "0.5", "--no-exo", "--json", "--quiet"]
    runs = []
    for noise in ("0.005", "0.005", "0"):
        assert main([*argv, "--motor-noise", noise]) == 0
        runs.append(json.loads(capsys.readouterr().out))
    noisy, again, quiet = runs
    assert (noisy["motor_noise"], quiet["motor_noise"]) == (0.005, 0.0)
    assert not noisy["fell"]
    # Drawn from the person's seeded generator: the same walk again, bit for bit.
    assert noisy["metabolic_net_w_per_kg"] == again["metabolic_net_w_per_kg"]
    # The fluctuations are the person's own torques, so their work is charged: at 0.005 of
    # M g L subject 0 costs 4.84 W/kg over these 30 s, 4.38 without.
    assert noisy["metabolic_net_w_per_kg"] > quiet["metabolic_net_w_per_kg"] + 0.25
    assert main([*argv, "--motor-noise", "0.05"]) == 2
    assert "motor_noise must be in [0, 0.02]" in capsys.readouterr().err
    assert main([*argv, "--motor-noise", "0.01", "--person", "reflex"]) == 2
    assert "motor_noise is the tracking person's" in capsys.readouterr().err


def test_walk_in_a_device_whose_strap_is_fitted_shorter(capsys: pytest.CaptureFixture[str]) -> None:
    argv = ["walk", "--subject", "0", "--minutes", "0.5", "--unpowered", "--json", "--quiet"]
    assert main([*argv, "--slack-deg", "15"]) == 0
    short = json.loads(capsys.readouterr().out)
    assert main(argv) == 0
    fitted = json.loads(capsys.readouterr().out)
    assert (short["slack_dorsiflexion_deg"], fitted["slack_dorsiflexion_deg"]) == (15.0, 25.0)
    # The walker dorsiflexes to 18-19.5 degrees in stance: past a strap slack to 15 the OFF
    # muscle pulls (brakes the dorsiflexion), inside the fitted one's 25 never.
    assert short["exo_peak_torque_nm_per_kg"] > 0.02
    assert fitted["exo_peak_torque_nm_per_kg"] == 0.0
    assert main([*argv, "--slack-deg", "35"]) == 2
    assert "slack_dorsiflexion_deg must be in [0, 30]" in capsys.readouterr().err
    assert main(["walk", "--minutes", "0.1", "--no-exo", "--slack-deg", "15"]) == 2
    assert "slack_dorsiflexion_deg fits the device's strap: exo is none" in capsys.readouterr().err


def test_walk_summary_says_where_the_net_goes(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["walk", "--minutes", "0.1", "--no-exo"]) == 0
    out = capsys.readouterr().out
    line = next(x for x in out.splitlines() if "net by joint" in x)
    assert "hip" in line and "knee" in line and "ankle" in line and "W/kg" in line


def test_walk_summary_tells_a_divergence_from_a_fall(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["walk", "--minutes", "0.05", "--no-exo", "--json", "--quiet"]) == 0
    result = json.loads(capsys.readouterr().out)
    assert result["fell"] is False and result["diverged"] is False
    assert "no fall" in _summarize(result)
    fell = {**result, "fell": True, "fell_at_s": 1.5}
    assert "FELL at 1.5 s" in _summarize(fell) and "diverged" not in _summarize(fell)
    diverged = _summarize({**fell, "diverged": True})
    assert "FELL at 1.5 s (the physics diverged: a numerical failure, not a fall)" in diverged
