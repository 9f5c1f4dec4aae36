"""Shaping parameters: the catalogue, settings over several, and sessions that optimize them."""

import json

import numpy as np
import pytest

from bilo import plugins, records
from bilo.backend import BackendRequest, GroundTruth, Mode, net_from_json
from bilo.backends.analytic import AnalyticSubject, create
from bilo.errors import ConfigError
from bilo.parameters import CATALOGUE, check_setting, never_opens, parameter_set
from bilo.plots import plot_run
from bilo.session import RunSpec, run, start_setting
from bilo.study import StudySpec, run_study


def test_parameter_sets_are_validated_and_put_in_catalogue_order():
    assert parameter_set(["end", "onset"]) == ("onset", "end")
    with pytest.raises(ConfigError, match="unknown parameter 'pressure'; known: onset, end"):
        parameter_set(["onset", "pressure"])
    with pytest.raises(ConfigError, match="named twice"):
        parameter_set(["onset", "onset"])
    with pytest.raises(ConfigError, match="no parameter"):
        parameter_set([])
    # The default search bounds lie inside each range by the seed's exploration c = 0.08.
    for p in CATALOGUE.values():
        assert p.bounds[0] - 0.08 == pytest.approx(p.low)
        assert p.bounds[1] + 0.08 == pytest.approx(p.high)


def test_settings_are_checked_against_each_parameters_range():
    assert check_setting({"end": 0.5, "onset": 0.3}, ("onset", "end"), "x") == (0.3, 0.5)
    with pytest.raises(ConfigError, match=r"end must be in \[0.3, 0.65\]"):
        check_setting({"onset": 0.3, "end": 0.7}, ("onset", "end"), "x")
    with pytest.raises(ConfigError, match=r"the rig takes the parameters \['onset'\]"):
        check_setting({"onset": 0.3, "end": 0.5}, ("onset",), "the rig")
    # Floating-point neighbours of the range's ends are inside it.
    assert check_setting({"onset": 0.21 - 0.08}, ("onset",), "x") == (0.21 - 0.08,)


def test_a_session_needs_the_onset_and_draws_every_start_within_its_bounds():
    with pytest.raises(ConfigError, match="must include the onset"):
        RunSpec(parameters=("end",))
    with pytest.raises(ConfigError, match=r"the rig takes settings of onset \(got onset\+end\)"):
        plugins.load(plugins.BACKENDS, "hardware")(BackendRequest(parameters=("onset", "end")))
    one = start_setting(RunSpec(seed=4))
    two = start_setting(RunSpec(seed=4, parameters=("end", "onset")))
    # The onset's start of a one-parameter session is that of the same seed's first draw.
    assert two[0] == one[0] and len(two) == 2
    assert 0.21 <= two[0] <= 0.50 and 0.38 <= two[1] <= 0.57
    assert start_setting(RunSpec(seed=4, start=0.3, parameters=("onset", "end")))[0] == 0.3
    narrow = RunSpec(seed=4, parameters=("onset", "end"), optimizer_options={"end_min": 0.5})
    assert start_setting(narrow)[1] >= 0.5


def test_ground_truth_over_two_parameters_to_json_and_back():
    subject = AnalyticSubject.draw(2)
    truth = subject.truth(("onset", "end"))
    record = json.loads(json.dumps(truth.to_json()))
    assert record["parameters"] == ["onset", "end"]
    assert len(record["axes"][0]) == 46 and len(record["axes"][1]) == 36  # 0.01 steps
    settings = np.array([[0.2, 0.45], [0.333, 0.512], [0.58, 0.65]])
    # Linear interpolation of a smooth surface on a 0.01 grid: within a hundredth of a W/kg.
    np.testing.assert_allclose(net_from_json(record, settings), truth.cost(settings), atol=0.01)
    assert truth.gross(Mode.POWERED, truth.optimum) == pytest.approx(
        subject.standing_w_per_kg + subject.x_max_w_per_kg - subject.depth_w_per_kg
    )
    assert truth.possible_reduction_pct() > truth.reduction_pct([0.3, 0.3])
    with pytest.raises(ValueError, match="optimum"):
        GroundTruth(truth.net_cost, 1.4, 3.0, 0.3, parameters=("onset", "end"), optimum=(0.3,))


def test_a_two_parameter_session_end_to_end(tmp_path):
    spec = RunSpec(
        backend="analytic",
        subject=2,
        optimizer="cmaes",
        minutes=30,
        seed=1,
        out_dir=tmp_path / "run",
        parameters=("onset", "end"),
    )
    summary = run(spec)
    truth = create(BackendRequest(subject=2, parameters=("onset", "end"))).subject.truth
    assert summary["parameters"] == ["onset", "end"]
    assert summary["setting_optimum"] == dict(zip(("onset", "end"), truth.optimum, strict=True))
    final = np.array(list(summary["setting_final"].values()))
    assert summary["p_final"] == final[0]
    assert summary["setting_error"] == pytest.approx(np.linalg.norm(final - truth.optimum))
    assert summary["p_optimum_sscm"] is None  # the SSCM protocol measures the onset alone
    rows = list(records.read_records(tmp_path / "run" / records.BREATHS))
    assert all(len(r["p_i"]) == 2 and len(r["p_k"]) == 2 for r in rows)
    # The regret by hand: the excess cost of every applied setting over the optimum's.
    h = np.array([r["h_s"] for r in rows])
    excess = truth.cost(np.array([r["p_i"] for r in rows])) - truth.cost(truth.optimum)[0]
    assert summary["regret_j_per_kg"] == pytest.approx(float(h @ excess))
    figures = plot_run(tmp_path / "run")
    assert [f.name for f in figures] == ["breaths.png", "path.png"]


def test_a_two_parameter_study_reports_the_distance_to_the_optimum(tmp_path):
    study = run_study(
        StudySpec(
            subjects=3,
            optimizers=("koller", "bo"),
            minutes=20,
            workers=1,
            out_dir=tmp_path / "study",
            parameters=("onset", "end"),
        )
    )
    assert study["parameters"] == ["onset", "end"]
    for name in ("koller", "bo"):
        runs = [r for r in study["per_run"] if r["optimizer"] == name]
        errors = [r["setting_error"] for r in runs]
        assert study["results"][name]["setting_error_mean"] == pytest.approx(np.mean(errors))
        # The SSCM day gives the tau; its onset-only optimum is no truth for two parameters.
        assert all("tau_sscm_s" in r and "p_error_sscm" not in r for r in runs)


def test_the_valve_never_opens_where_the_end_comes_at_or_before_the_onset() -> None:
    assert not never_opens({"onset": 0.4, "end": 0.41})
    assert never_opens({"onset": 0.4, "end": 0.4})
    assert never_opens({"onset": 0.5, "end": 0.3})
    # One parameter alone says nothing of the other's default.
    assert not never_opens({"onset": 0.58}) and not never_opens({"end": 0.3})
