"""The experiment scripts still run: each with the smallest arguments, as a user would call it.

Their full runs are by hand (their READMEs); these only catch a script that no longer works
with the package, such as a renamed function or key.
"""

import importlib.util
import json
import math
import subprocess
import sys
from pathlib import Path

import pytest

from sim.person import REFERENCE_OFFSETS

ROOT = Path(__file__).parents[1]

pytestmark = pytest.mark.slow


def _call(script: str, *args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, str(ROOT / "experiments" / script), *args],
        capture_output=True,
        text=True,
        timeout=300,
        cwd=ROOT,
    )


def _run(script: str, *args: str) -> str:
    done = _call(script, *args)
    assert done.returncode == 0, done.stderr[-2000:]
    return done.stdout


def test_tau_precision(tmp_path: Path) -> None:
    out = _run("tau_precision/run.py", "--backend", "analytic", "--subjects", "2", "--seeds", "2")
    assert "| 1 |" in out and "of 4 days within 20% of the true tau" in out


def test_push_recovery(tmp_path: Path) -> None:
    rows = tmp_path / "push.jsonl"
    args = ["--subjects", "0", "--dv", "0.1", "--moments", "1", "--after", "1", "--workers", "1"]
    out = _run("push_recovery/run.py", *args, "--out", str(rows))
    assert "0 of 2 pushed walks fell" in out
    assert len(rows.read_text().splitlines()) == 2


def test_push_recovery_keeping_its_place_on_the_belt(tmp_path: Path) -> None:
    rows = tmp_path / "push.jsonl"
    args = ["--subjects", "0", "--dv", "0.1", "--moments", "1", "--after", "1", "--workers", "1"]
    out = _run("push_recovery/run.py", *args, "--belt-gain", "1", "--out", str(rows))
    assert "keeping its place on the belt (gain 1): 0 of 2 pushed walks fell" in out
    assert {r["belt_gain"] for r in map(json.loads, rows.read_text().splitlines())} == {1.0}
    refused = _refused("push_recovery/run.py", "--person", "reflex", "--belt-gain", "1")
    assert "belt_gain is the tracking person's" in refused


def test_switch_robustness(tmp_path: Path) -> None:
    rows = tmp_path / "switch.jsonl"
    args = ["--subjects", "0", "--from", "0.13", "0.3", "--holds", "1", "--after", "1"]
    out = _run("switch_robustness/run.py", *args, "--workers", "1", "--out", str(rows))
    assert "onset 0.13 0.3 -> 0.58: 0 of 2 fell, 0 of them before the jump" in out
    assert len(rows.read_text().splitlines()) == 2


@pytest.mark.parametrize(
    ("option", "said", "field", "refused_with", "reason"),
    [
        (
            ["--belt-gain", "1"],
            "(keeping its place on the belt (gain 1))",
            ("belt_gain", 1.0),
            ["--person", "reflex", "--belt-gain", "1"],
            "belt_gain is the tracking person's",
        ),
        (
            ["--slack-deg", "15"],
            "(strap slack to 15 degrees)",
            ("slack_dorsiflexion_deg", 15.0),
            ["--slack-deg", "31"],
            "slack_dorsiflexion_deg must be in [0, 30]",
        ),
    ],
    ids=["belt", "strap"],
)
def test_switch_robustness_with_the_walker_options(
    tmp_path: Path,
    option: list[str],
    said: str,
    field: tuple[str, float],
    refused_with: list[str],
    reason: str,
) -> None:
    rows = tmp_path / "switch.jsonl"
    args = ["--subjects", "0", "--holds", "1", "--after", "1", *option]
    out = _run("switch_robustness/run.py", *args, "--workers", "1", "--out", str(rows))
    assert f"{said}, onset 0.13 -> 0.58: 0 of 1 fell" in out
    assert json.loads(rows.read_text())[field[0]] == field[1]
    assert reason in _refused("switch_robustness/run.py", *refused_with)


def test_push_recovery_with_frontier_factors(tmp_path: Path) -> None:
    found = tmp_path / "frontier.json"
    found.write_text(json.dumps({"log_factors": {"torso_kd": math.log(1.25)}}))
    args = ["--subjects", "0", "--dv", "0.1", "--moments", "1", "--after", "1", "--workers", "1"]
    out = _run("push_recovery/run.py", *args, "--factors", str(found))
    assert f"no device, factors of {found}: 0 of 2 pushed walks fell" in out


def test_switch_robustness_with_frontier_factors(tmp_path: Path) -> None:
    from sim.calibration import gains_for

    found = tmp_path / "frontier.json"
    found.write_text(json.dumps({"log_factors": {"torso_kd": math.log(1.25)}}))
    rows = tmp_path / "switch.jsonl"
    args = ["--subjects", "0", "--holds", "1", "--after", "1", "--factors", str(found)]
    out = _run("switch_robustness/run.py", *args, "--workers", "1", "--out", str(rows))
    assert f"factors of {found}" in out and "0 of 1 fell" in out
    walked = json.loads(rows.read_text())["gains"]
    own = gains_for(0)
    assert walked["torso_kd"] == pytest.approx(1.25 * own.torso_kd, rel=1e-12)
    assert walked["torso_kp"] == own.torso_kp
    found.write_text(json.dumps({"log_factors": {"torso_stiffness": 0.1}}))
    done = subprocess.run(
        [
            sys.executable,
            str(ROOT / "experiments/switch_robustness/run.py"),
            "--factors",
            str(found),
        ],
        capture_output=True,
        text=True,
        cwd=ROOT,
    )
    assert done.returncode == 2 and "names no such gains: torso_stiffness" in done.stderr


def test_calibration_ship(tmp_path: Path) -> None:
    args = ["--subjects", "1", "--evaluations", "1", "--workers", "1", "--table"]
    out = _run("calibration/ship.py", *args, "--out", str(tmp_path))
    assert "subject 0: cost" in out and "| 0 |" in out
    assert (tmp_path / "subject-0000.json").is_file()


def test_gait_frontier(tmp_path: Path) -> None:
    found = tmp_path / "frontier.json"
    short = ["--warmup", "2", "--seconds", "2"]
    args = ["--subjects", "0", "--evaluations", "2", "--popsize", "2", *short, "--out", str(found)]
    assert "2 evaluations: best cost" in _run("gait_search/frontier.py", *args)
    record = json.loads(found.read_text())
    assert record["evaluations"] == 2 and "torso_lean_deg" in record["log_factors"]
    out = _run("gait_search/frontier.py", "--check", str(found), "--check-subjects", "0", *short)
    assert "| 0 | no |" in out
    worn = [*args[:-1], str(tmp_path / "worn.json"), "--worn", "0.3", "--worn-after", "0", "0.5"]
    assert "0 worn walks fell" in _run("gait_search/frontier.py", *worn)
    walks = json.loads((tmp_path / "worn.json").read_text())["walks"]
    assert [(w["onset"], w["delay_s"]) for w in walks] == [(None, 0.0), (0.3, 0.0), (0.3, 0.5)]
    assert all(w["net"] > 0 for w in walks)
    refs = [*args[:-1], str(tmp_path / "refs.json"), "--references", "--start", str(found)]
    assert "2 evaluations: best cost" in _run("gait_search/frontier.py", *refs)
    record = json.loads((tmp_path / "refs.json").read_text())
    assert set(record["offsets_deg"]) == set(REFERENCE_OFFSETS)
    assert record["log_factors"].keys() == json.loads(found.read_text())["log_factors"].keys()
    check = ["--check", str(tmp_path / "refs.json"), "--check-subjects", "0", *short]
    assert "| 0 | no |" in _run("gait_search/frontier.py", *check)


def test_walk_benchmark(tmp_path: Path) -> None:
    rows = tmp_path / "walks.jsonl"
    args = ["--minutes", "0.1", "--subjects", "0", "--onsets", "0.3", "--events-minutes", "0"]
    out = _run("walk_benchmark/run.py", *args, "--out", str(rows))
    assert "| 0 | powered | 0.3 | False |" in out
    assert "| subject | exo | p | hip W/kg |" in out
    assert len(rows.read_text().splitlines()) == 2
    assert {r["belt_gain"] for r in map(json.loads, rows.read_text().splitlines())} == {0.0}


def test_walk_benchmark_keeping_its_place_on_the_belt(tmp_path: Path) -> None:
    rows = tmp_path / "walks.jsonl"
    args = ["--minutes", "0.1", "--subjects", "0", "--onsets", "--events-minutes", "0"]
    _run("walk_benchmark/run.py", *args, "--belt-gain", "1", "--out", str(rows))
    assert json.loads(rows.read_text())["belt_gain"] == 1.0
    refused = _refused("walk_benchmark/run.py", "--person", "reflex", "--belt-gain", "1")
    assert "belt_gain is the tracking person's" in refused


def test_validation_study(tmp_path: Path) -> None:
    args = ["--backend", "analytic", "--subjects", "2", "--minutes", "5"]
    out = _run("validation_study/run.py", *args, "--out", str(tmp_path / "study"))
    assert "koller" in out and "| 1 |" in out


def test_validation_study_shows_the_run_of_a_subject_whose_sscm_day_failed() -> None:
    spec = importlib.util.spec_from_file_location(
        "validation_study_run", ROOT / "experiments" / "validation_study" / "run.py"
    )
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    run = {
        "subject": 4,
        "tau_true_s": 51.6,
        "p_optimum": 0.292,
        "p_start": 0.499,
        "p_final": 0.307,
        "steps": 2,
        "p_error": 0.015,
        "reduction_final_pct": 12.1,
        "reduction_optimal_pct": 12.9,
    }
    day = {"tau_sscm_s": 53.3, "p_optimum_sscm_day": 0.331, "p_error_sscm": 0.024}
    rows = module.per_subject(
        {"per_run": [run, {**run, **day, "subject": 5}, {"subject": 6, "failed": "fell"}]}
    ).splitlines()
    assert rows[2] == (
        "| 4 | 51.6 | day failed | - | 0.292 | 0.499 | 0.307 | 2 | 0.015 | - | 12.1 / 12.9 |"
    )
    assert rows[3] == (
        "| 5 | 51.6 | 53.3 | 0.331 | 0.292 | 0.499 | 0.307 | 2 | 0.015 | 0.024 | 12.1 / 12.9 |"
    )
    assert rows[4] == "| 6 | failed: fell |"


def test_optimizer_comparison(tmp_path: Path) -> None:
    args = ["--backend", "analytic", "--subjects", "2", "--minutes", "5"]
    out = _run("optimizer_comparison/run.py", *args, "--out", str(tmp_path / "study"))
    assert all(f"| {name} | 2 |" in out for name in ("koller", "felt", "cmaes", "bo", "sscm"))


def test_analytic_validation(tmp_path: Path) -> None:
    args = ["--subjects", "4", "--minutes", "5", "--out", str(tmp_path / "study")]
    assert '"never_stepped_fraction"' in _run("analytic_validation/run.py", *args)


def test_exo_walk(tmp_path: Path) -> None:
    rows = tmp_path / "exo.jsonl"
    out = _run("exo_walk/run.py", "--subjects", "0", "--minutes", "0.1", "--out", str(rows))
    assert "with the powered device" in out and rows.exists()


def test_switch_robustness_at_heel_strike(tmp_path: Path) -> None:
    rows = tmp_path / "switch.jsonl"
    args = ["--subjects", "0", "--from", "0.13", "--holds", "1", "--after", "1", "--at-heel-strike"]
    out = _run("switch_robustness/run.py", *args, "--workers", "1", "--out", str(rows))
    assert "(at heel strike), onset 0.13 -> 0.58: 0 of 1 fell" in out
    assert [json.loads(line)["at_heel_strike"] for line in rows.read_text().splitlines()] == [True]


def test_exo_wearing(tmp_path: Path) -> None:
    rows = tmp_path / "wearing.jsonl"
    out = _run("exo_walk/wearing.py", "--subjects", "0", "--minutes", "0.02", "--out", str(rows))
    walks = {r["device"]: r for r in map(json.loads, rows.read_text().splitlines())}
    assert set(walks) == {"none", "shipped", "shank", "weightless"}
    assert out.count("| 0 | ") == 8  # each walk in both tables
    # A weightless idle device is slack: the walk is the one without a device (but for the
    # summation order of a model with two more actuators, about 1e-14 W/kg).
    none, weightless = walks["none"], walks["weightless"]
    assert weightless["speed_mps"] == none["speed_mps"]
    assert weightless["net_w_per_kg"] == pytest.approx(none["net_w_per_kg"], rel=1e-12)
    assert walks["shipped"]["net_w_per_kg"] > walks["none"]["net_w_per_kg"]


def test_force_cost(tmp_path: Path) -> None:
    rows = tmp_path / "force.jsonl"
    onsets = ["0.13", "0.23", "0.33", "0.43", "0.58"]
    args = ["--subjects", "0", "--onsets", *onsets, "--shares", "0.25", "--workers", "2"]
    out = _run("landscapes/force_cost.py", *args, "--out", str(rows))
    assert "| plantarflexor | 0.25 | " in out and "| every_joint | 0 | " in out
    walks = {r["p"]: r for r in map(json.loads, rows.read_text().splitlines())}
    assert set(walks) == {None, 0.13, 0.23, 0.33, 0.43, 0.58}
    # The device takes over part of the person's plantarflexion moment, the more the earlier
    # it pulls (at 0.58 it never pulls); an unassisted person's mean plantarflexion moment is a
    # few tenths of N m/kg.
    moment = [walks[p]["plantarflexor_nm_per_kg"] for p in (0.13, 0.23, 0.33, 0.43, None)]
    assert moment == sorted(moment) and moment[0] < 0.7 * moment[-1]
    assert walks[0.58]["plantarflexor_nm_per_kg"] == walks[None]["plantarflexor_nm_per_kg"]
    assert 0.3 < moment[-1] < 1.5
    # The walker keeps about the belt's speed, each walk its own: the shipped person keeps a
    # pace of its own, unpowered below the belt's, and ends metres behind its place on it.
    assert all(1.1 < walks[p]["speed_mps"] < 1.3 for p in walks)
    assert all(
        (walks[p]["belt_gain"], walks[p]["slack_dorsiflexion_deg"]) == (0.0, 25.0) for p in walks
    )
    assert walks[None]["speed_mps"] < 1.19 and walks[None]["behind_m"] > 3.0
    assert "belt gain 0, strap slack to 25 degrees\n" in out
    assert "| subject | unpowered | 0.13 | 0.23 | 0.33 | 0.43 | 0.58 |" in out
    assert _run("landscapes/force_cost.py", *args, "--table", str(rows)) == out


def test_force_cost_with_the_person_keeping_its_place_on_the_belt(tmp_path: Path) -> None:
    rows = tmp_path / "belt.jsonl"
    onsets = ["0.13", "0.23", "0.33", "0.43", "0.58"]
    args = ["--subjects", "0", "--onsets", *onsets, "--belt-gain", "1", "--workers", "2"]
    out = _run("landscapes/force_cost.py", *args, "--out", str(rows))
    assert "belt gain 1, strap slack to 25 degrees\n" in out
    walks = {r["p"]: r for r in map(json.loads, rows.read_text().splitlines())}
    # Subject 0 walks 1.15-1.19 m/s on its own (above); keeping its place, at the belt's speed
    # in every condition, a few tenths of a metre behind its place.
    assert all(abs(walks[p]["speed_mps"] - 1.2) < 0.003 for p in walks)
    assert all(0.0 < walks[p]["behind_m"] < 0.5 for p in walks)
    assert "belt_gain must be in [0, 5]" in _refused("landscapes/force_cost.py", "--belt-gain", "9")
    refused = _refused("landscapes/force_cost.py", "--slack-deg", "40")
    assert "slack_dorsiflexion_deg must be in [0, 30]" in refused


def test_force_cost_with_the_strap_fitted_shorter(tmp_path: Path) -> None:
    rows = tmp_path / "short.jsonl"
    onsets = ["0.13", "0.23", "0.33", "0.43", "0.58"]
    args = ["--subjects", "0", "--onsets", *onsets, "--belt-gain", "1", "--slack-deg", "15"]
    out = _run("landscapes/force_cost.py", *args, "--workers", "2", "--out", str(rows))
    assert "belt gain 1, strap slack to 15 degrees\n" in out
    walks = {r["p"]: r for r in map(json.loads, rows.read_text().splitlines())}
    assert all(walks[p]["slack_dorsiflexion_deg"] == 15.0 for p in walks)
    # Held on the belt in the fitted device, subject 0's least cost of these onsets is 8% below
    # the idle device's, and 0.13 costs more than the idle device (`belt.jsonl`,
    # `experiments/landscapes/README.md`); with the strap 10 degrees shorter the muscle pulls
    # further into the push-off: the least cost inside the range is more than 10% below the
    # idle device's (which brakes a little more), and every onset up to 0.43 saves.
    net = {p: walks[p]["net_w_per_kg"] for p in walks}
    least = min(net, key=lambda p: net[p])
    assert least in (0.23, 0.33, 0.43)
    assert net[least] < 0.9 * net[None]
    assert all(net[p] < net[None] for p in (0.13, 0.23, 0.33, 0.43))


def _refused(script: str, *args: str) -> str:
    """A script's refusal: exit 2 and its reason on stderr."""
    done = _call(script, *args)
    assert done.returncode == 2, done.stderr[-2000:]
    return done.stderr


@pytest.mark.parametrize(
    ("args", "reason"),
    [
        (["--calibration", "0"], "--calibration needs --against"),
        (["--against", "HEAD", "--subjects", "0"], "subjects [0] have calibrations of their own"),
        (
            ["--against", "HEAD", "--subjects", "20", "--calibration", "30"],
            "subject 30 has no shipped calibration to search again",
        ),
    ],
)
def test_rekey_refuses_before_it_walks(args: list[str], reason: str) -> None:
    before = _shipped_state()
    assert reason in _refused("landscapes/rekey.py", *args)
    assert _shipped_state() == before


def _shipped_state() -> dict[str, bytes]:
    files = [*(ROOT / "sim" / "landscapes").glob("*.json")]
    files += (ROOT / "sim" / "calibrations").glob("*.json")
    return {path.name: path.read_bytes() for path in files}


def _revision_with_another_search() -> str | None:
    """The newest revision whose sim/calibrate.py has other code than the present one's."""
    from sim.provenance import code_text

    present = code_text((ROOT / "sim" / "calibrate.py").read_text())
    log = subprocess.run(
        ["git", "-C", str(ROOT), "log", "--format=%H", "--", "sim/calibrate.py"],
        capture_output=True,
        text=True,
    )
    for commit in log.stdout.split():
        old = subprocess.run(
            ["git", "-C", str(ROOT), "show", f"{commit}~1:sim/calibrate.py"],
            capture_output=True,
            text=True,
        )
        if old.returncode == 0 and code_text(old.stdout) != present:
            return f"{commit}~1"
    return None


def test_rekey_refuses_calibrations_whose_search_changed() -> None:
    revision = _revision_with_another_search()
    if revision is None:
        pytest.skip("no git history of sim/calibrate.py here")
    before, trees = _shipped_state(), _worktrees()
    stderr = _refused("landscapes/rekey.py", "--against", revision, "--subjects", "20")
    assert f"the code of sim/calibrate.py differs from {revision}'s" in stderr
    # Nothing re-keyed, and the worktree it read REV's code from is gone.
    assert _shipped_state() == before and _worktrees() == trees


def _worktrees() -> str:
    found = subprocess.run(
        ["git", "-C", str(ROOT), "worktree", "list"], capture_output=True, text=True
    )
    return found.stdout


def test_activation(tmp_path: Path) -> None:
    rows = tmp_path / "activation.jsonl"
    args = ["--subjects", "0", "--lags", "0", "0.025", "--grid-step", "0.1125", "--workers", "2"]
    out = _run("landscapes/activation.py", *args, "--out", str(rows))
    found = {r["activation_s"]: r for r in map(json.loads, rows.read_text().splitlines())}
    assert set(found) == {0.0, 0.025} and "| 25 | 0 | " in out
    # Without a lag the person is the shipped one: its unpowered walk is the shipped
    # landscape's to the last bit. A 25 ms lag costs it more.
    shipped = json.loads((ROOT / "sim" / "landscapes" / "subject-0000.json").read_text())
    assert found[0.0]["unpowered_net_w_per_kg"] == shipped["unpowered_net_w_per_kg"]
    assert found[0.025]["unpowered_net_w_per_kg"] > shipped["unpowered_net_w_per_kg"] + 0.1
    assert _run("landscapes/activation.py", "--table", str(rows)) == out
