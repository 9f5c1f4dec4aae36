"""The loop end to end on the simulated backends: a short sim run and a seeded surrogate study."""

import json

import numpy as np
import pytest

from bilo import records
from bilo.cli import main
from bilo.study import StudySpec, run_study


def test_a_short_sim_run_end_to_end(tmp_path, capsys):
    out = tmp_path / "run"
    argv = ["run", "--backend", "sim", "--minutes", "3", "--seed", "2", "--json", "--quiet"]
    assert main([*argv, "--out", str(out)]) == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["backend"] == "sim" and summary["completed"]
    # About 19 breaths a minute for 3 minutes (irregular intervals, CV 0.25).
    assert 45 <= summary["breaths"] <= 70
    rows = list(records.read_records(out / records.BREATHS))
    assert len(rows) == summary["breaths"]
    assert rows[-1]["t_s"] == pytest.approx(180.0, abs=10.0)
    # Every breath's onset lies within the safety bounds widened by the exploration's c = 0.08.
    p_i = np.array([r["p_i"] for r in rows], dtype=float)
    assert np.all((p_i >= 0.13 - 1e-9) & (p_i <= 0.58 + 1e-9))
    # The measurement is a walking person's gross cost with SNR-4 noise around it.
    y = np.array([r["y"] for r in rows])
    assert 4.0 < y[len(y) // 2 :].mean() < 16.0
    truth = json.loads((out / records.TRUTH).read_text())
    assert truth["p_optimum"] == summary["p_optimum"]
    # A loose floor (a loaded CI machine); the speed figures are benchmarks (README, notes).
    assert summary["realtime_factor"] > 10


def _surrogate_runs(tmp_path, backend_options=None):
    """The runs of the seed's optimizer on 16 subjects' landscapes, 50 minutes, seeds 0-2."""
    runs = []
    for seed in range(3):
        study = run_study(
            StudySpec(
                backend="surrogate",
                subjects=16,
                minutes=50.0,
                seed=seed,
                out_dir=tmp_path / f"seed{seed}",
                sscm=False,
                backend_options=backend_options or {},
            )
        )
        runs += study["per_run"]
    assert len(runs) == 48
    return runs


@pytest.mark.slow
def test_surrogate_study_converges_as_recorded(tmp_path):
    """The seeded regression of convergence on the simulated subjects' landscapes."""
    runs = _surrogate_runs(tmp_path)
    errors = np.array([r["p_error"] for r in runs])
    starts = np.array([abs(r["p_start"] - r["p_optimum"]) for r in runs])
    assert errors.mean() <= starts.mean()
    assert errors.mean() <= SURROGATE_ERROR_BOUND
    # A loop that never steps would end where it started and pass the two bounds above; each run
    # that steps must end nearer its optimum than it started, or within WITHIN of it (a run that
    # starts closer to an interior optimum than one step can only land on its other side).
    moved = np.flatnonzero([r["steps"] > 0 for r in runs])
    assert len(moved) >= SURROGATE_MIN_STEPPED
    ended, began = errors[moved], starts[moved]
    assert np.all((ended < began) | (ended <= WITHIN))


@pytest.mark.slow
def test_surrogate_study_steps_toward_the_optimum_where_the_landscapes_are_deep(tmp_path):
    """The seeded regression of convergence where the seed's optimizer moves: the shipped
    landscapes of the person held on the belt in the shorter strap's device (10-14% deep, every
    optimum inside the range; `experiments/validation_study/README.md`)."""
    runs = _surrogate_runs(tmp_path, {"belt_gain": 1, "slack_dorsiflexion_deg": 15})
    errors = np.array([r["p_error"] for r in runs])
    starts = np.array([abs(r["p_start"] - r["p_optimum"]) for r in runs])
    assert max(r["p_optimum"] for r in runs) < 0.45
    assert errors.mean() <= DEEP_ERROR_BOUND < starts.mean()
    stepped = [r for r in runs if r["steps"] > 0]
    assert len(stepped) >= DEEP_MIN_STEPPED
    # The seed's behaviour: a run that steps goes toward its optimum (past it, on the steep
    # rise above 0.41, as often as not), unless it started within WITHIN of it, where the
    # measured gradient is mostly noise.
    for r in stepped:
        toward = (r["p_final"] - r["p_start"]) * (r["p_optimum"] - r["p_start"]) > 0
        assert toward or abs(r["p_start"] - r["p_optimum"]) <= WITHIN, r["subject"]


@pytest.mark.slow
def test_surrogate_study_moves_toward_the_optimum_where_the_landscapes_are_smooth(tmp_path):
    """The seeded regression of convergence closest to the seed's: the shipped landscapes of the
    person held on the belt in the shorter strap's device whose joint torques fluctuate
    (`motor_noise` 0.005; 10.6-15.1% deep, one interior minimum for 12 of 16,
    `experiments/landscapes/README.md`, "Motor noise")."""
    options = {"belt_gain": 1, "slack_dorsiflexion_deg": 15, "motor_noise": 0.005}
    runs = _surrogate_runs(tmp_path, options)
    errors = np.array([r["p_error"] for r in runs])
    starts = np.array([abs(r["p_start"] - r["p_optimum"]) for r in runs])
    assert errors.mean() <= SMOOTH_ERROR_BOUND < starts.mean()
    stepped = [r for r in runs if r["steps"] > 0]
    assert len(stepped) >= SMOOTH_MIN_STEPPED
    nearer = [
        r
        for r in stepped
        if abs(r["p_final"] - r["p_optimum"]) < abs(r["p_start"] - r["p_optimum"])
    ]
    assert len(nearer) >= SMOOTH_MIN_NEARER_FRACTION * len(stepped)


# Recorded on the landscapes of the least-effort calibrations (2026-12-25, sim/calibrate.py;
# subjects 0-15), the breath noise at each subject's SNR of a person's gross cost
# (sim.backend.breathing_of): the seed's optimizer ended 0.189 from the optima on average
# (standard error 0.015) from starts 0.196 away; 7 of the 48 runs stepped, 6 ending nearer
# (0.104 away on average, from 0.148) and one, started 0.017 from subject 0's optimum at 0.428,
# on its other side 0.036 away. Most optima lie at 0.13, below the safety bounds [0.21, 0.50],
# so a step there ends at least 0.08 away; subjects 0, 2, 8 and 14 have theirs at 0.42-0.43.
# The landscapes are 3-8% deep: the runs mostly sit still, their confidence test unmet (4 of 48
# stepped on the landscapes before, 16 of 48 before 2026-12-21). The error bound leaves about
# two standard errors of margin.
SURROGATE_ERROR_BOUND = 0.22
WITHIN = 0.05
SURROGATE_MIN_STEPPED = 2
# Recorded on the belt-held, shorter-strap landscapes (2026-12-25, sim.person.BELT_EASE_LIMIT;
# optima 0.284-0.409): the runs ended 0.056 from the optima on average (standard error 0.006)
# from starts 0.073 away; 22 of 48 stepped, 15 ending nearer. Every one of the 22 moved toward
# its optimum but one, subject 0 on seed 2, which started 0.018 from it; six started above 0.41
# and stepped past their optimum by more than they had started from it. The error bound leaves
# about two standard errors of margin; the step count a third of the 22.
DEEP_ERROR_BOUND = 0.068
DEEP_MIN_STEPPED = 15
# Recorded on the same person with motor noise 0.005 (2026-12-25, last; optima 0.263-0.399): the
# runs ended 0.052 from the optima on average (standard error 0.004) from starts 0.100 away; 25 of
# 48 stepped and 24 of them ended nearer (subject 7 on one seed stepped from 0.451 across its
# optimum at 0.399 to 0.321). The error bound leaves two standard errors of margin; the step
# count a fifth of the 25.
SMOOTH_ERROR_BOUND = 0.060
SMOOTH_MIN_STEPPED = 20
SMOOTH_MIN_NEARER_FRACTION = 0.9
