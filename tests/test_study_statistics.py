"""The seeded statistical regression of the seed's optimizer on the analytic backend."""

import pytest

from bilo.study import StudySpec, run_study


@pytest.mark.slow
def test_two_hundred_subjects_fifty_minutes(tmp_path):
    study = run_study(
        StudySpec(
            backend="analytic",
            subjects=200,
            minutes=50.0,
            seed=0,
            out_dir=tmp_path / "study",
            # The optimizer's own regression: with the subjects' true tau, not an SSCM day's fit.
            sscm=False,
        )
    )
    r = study["results"]["koller"]
    # An idealized landscape is easier than people (the seed: 0.097 +- 0.077 on 8 humans).
    assert 0.015 <= r["p_error_mean"] <= 0.07
    assert r["reduction_final_mean"] <= r["reduction_optimal_mean"]
    assert 10.0 < r["reduction_optimal_mean"] < 30.0
    assert r["tau_mean"] == pytest.approx(47.8, abs=3.0)
    assert len(study["per_run"]) == 200
