import json
import os
import signal
import subprocess
import sys
import time
import warnings
from pathlib import Path

import numpy as np
import pytest

from bilo import records
from bilo import study as study_module
from bilo.backends import analytic
from bilo.cli import main
from bilo.commands.run import summarize as run_summary
from bilo.commands.sscm import summarize as sscm_summary
from bilo.commands.study import summarize as study_summary
from bilo.errors import ConfigError, RunError
from bilo.study import StudySpec, run_study

BILO = str(Path(sys.executable).with_name("bilo"))
RUN_KEYS = {
    "backend",
    "subject",
    "optimizer",
    "minutes",
    "seed",
    "p_start",
    "p_final",
    "p_optimum",
    "p_error",
    "breaths",
    "steps",
    "wall_s",
    "realtime_factor",
    "out_dir",
}
TIMING = {"wall_s", "realtime_factor", "out_dir"}
SSCM_DAY_KEYS = {"tau_sscm_s", "p_optimum_sscm_day", "p_error_sscm"}


def _json(capsys, argv):
    assert main(argv) == 0
    out = capsys.readouterr().out
    assert out.count("\n") == 1, "exactly one JSON object on stdout"
    return json.loads(out)


def test_run_json_has_the_interface_keys(tmp_path, capsys):
    r = _json(
        capsys, ["run", "--backend", "analytic", "--json", "--quiet", "--out", str(tmp_path / "r")]
    )
    assert set(r) >= RUN_KEYS
    assert r["backend"] == "analytic" and r["optimizer"] == "koller" and r["minutes"] == 50
    assert r["p_error"] == pytest.approx(abs(r["p_final"] - r["p_optimum"]))
    assert 0.21 <= r["p_start"] <= 0.50 and 0.21 <= r["p_final"] <= 0.50
    summary = json.loads((tmp_path / "r" / records.SUMMARY).read_text())
    assert summary == r
    assert len(list(records.read_records(tmp_path / "r" / records.BREATHS))) == r["breaths"]


def test_same_seed_same_json_bit_for_bit(tmp_path, capsys):
    def run(seed, name):
        argv = [
            "run",
            "--backend",
            "analytic",
            "--subject",
            "3",
            "--seed",
            str(seed),
            "--json",
            "--quiet",
            "--out",
            str(tmp_path / name),
        ]
        return _json(capsys, argv)

    a, b, c = run(7, "a"), run(7, "b"), run(8, "c")
    strip = lambda r: json.dumps({k: v for k, v in r.items() if k not in TIMING})  # noqa: E731
    assert strip(a) == strip(b)
    assert strip(a) != strip(c)
    assert (tmp_path / "a" / records.BREATHS).read_bytes() == (
        tmp_path / "b" / records.BREATHS
    ).read_bytes()


def test_human_summary(tmp_path, capsys):
    assert main(["run", "--backend", "analytic", "--quiet", "--out", str(tmp_path / "r")]) == 0
    out = capsys.readouterr().out
    assert "true optimum" in out and "reduction reached" in out and str(tmp_path / "r") in out


def test_a_run_without_a_step_says_why(tmp_path, capsys):
    argv = ["run", "--backend", "analytic", "--quiet", "--minutes", "14"]
    # A threshold no gradient can pass: every test fails, and the summary gives its best weight.
    assert main([*argv, "--opt", "w_thresh=0.999999", "--out", str(tmp_path / "r")]) == 0
    out = capsys.readouterr().out
    summary = json.loads((tmp_path / "r" / records.SUMMARY).read_text())
    assert summary["steps"] == 0 and summary["evaluations"] == 2
    assert f"w_1 peaked at {summary['w_1_max']:.2f} in 2 tests" in out
    assert "a step needs more than 0.999999" in out
    assert main([*argv[:-1], "2", "--out", str(tmp_path / "s")]) == 0
    assert "no step: the first window had not ended" in capsys.readouterr().out


def test_run_over_two_parameters_summarises_the_setting(tmp_path, capsys):
    argv = ["run", "--backend", "analytic", "--param", "onset", "end", "--minutes", "10"]
    assert main([*argv, "--quiet", "--out", str(tmp_path / "r")]) == 0
    out = capsys.readouterr().out
    assert "setting: start onset 0." in out and ", end 0." in out and "true optimum onset" in out
    r = _json(capsys, [*argv, "--json", "--quiet", "--out", str(tmp_path / "j")])
    assert set(r) >= RUN_KEYS | {"setting_start", "setting_final", "setting_optimum"}
    assert list(r["setting_final"]) == ["onset", "end"] and r["parameters"] == ["onset", "end"]
    never = "the valve never opens"
    assert (never in out) == (r["setting_final"]["end"] <= r["setting_final"]["onset"])
    idle = {**r, "setting_final": {"onset": 0.497, "end": 0.41}}
    assert never in run_summary(idle)
    assert never not in run_summary({**r, "setting_final": {"onset": 0.41, "end": 0.497}})


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["run", "--backend", "analytic", "--minutes", "-1"], "minutes must be in (0, 1440]"),
        (["run", "--backend", "analytic", "--start", "0.9"], "start must be in [0.21, 0.5]"),
        (["run", "--backend", "nope"], "unknown backend 'nope' (choose from: analytic"),
        (["run", "--backend", "analytic", "--optimizer", "nope"], "unknown optimizer 'nope'"),
        (
            ["run", "--backend", "analytic", "--subject", "-2"],
            "subject must be an integer in [0, inf)",
        ),
        (["run", "--minutes", "soon"], "invalid float value: 'soon'"),
        (["study", "--backend", "analytic", "--subjects", "0"], "subjects must be an integer"),
        (["walkies"], "invalid choice: 'walkies'"),
        (["sscm", "--backend", "analytic", "--minutes", "3"], "bilo sscm: error: unrecognized"),
        (["run", "--param", "onset", "pressure"], "argument --param: invalid choice: 'pressure'"),
        (
            ["run", "--backend", "analytic", "--rerun-rate", "body_hz=fast"],
            "--rerun-rate body_hz must be a number of Hz",
        ),
        (["run", "--backend", "analytic", "--param", "end"], "parameters must include the onset"),
        (
            ["sscm", "--backend", "analytic", "--backend-opt", "person=reflex"],
            "unknown analytic option",
        ),
        (
            ["sscm", "--backend", "surrogate", "--backend-opt", "person=robot"],
            "person must be tracking or reflex (got 'robot')",
        ),
        (["run", "--backend", "analytic", "--backend-opt", "nosuch=1"], "unknown analytic option"),
        (
            ["study", "--backend", "analytic", "--subjects", "2", "--backend-opt", "nosuch=1"],
            "unknown analytic option",
        ),
        (["study", "--backend", "nope"], "unknown backend 'nope'"),
        (
            ["study", "--backend", "analytic", "--optimizer", "koller", "felt", "koller"],
            "optimizers must differ (named twice: koller)",
        ),
        (
            ["run", "--backend", "analytic", "--rerun", "nowhere/x.rrd"],
            "--rerun 'nowhere/x.rrd': no folder 'nowhere' to write it in",
        ),
    ],
)
def test_bad_arguments_exit_2_with_one_line(tmp_path, argv, message):
    out = ["--out", str(tmp_path / "x")] if argv[0] != "walkies" else []
    proc = subprocess.run([BILO, *argv, *out], capture_output=True, text=True, cwd=tmp_path)
    assert proc.returncode == 2
    assert proc.stdout == ""
    assert proc.stderr.count("\n") == 1 and message in proc.stderr
    # Nothing is left behind, so the corrected command can use the same --out.
    assert list(tmp_path.iterdir()) == []


def test_a_run_refused_after_its_first_breaths_keeps_its_records(tmp_path, monkeypatch):
    from bilo import session

    def refuse(*args, **kwargs):
        # A refusal once breaths are on disk (a backend refusing a setting mid-run).
        (tmp_path / "run" / records.BREATHS).write_text('{"breath": 1}\n')
        raise ConfigError("onset must be in [0.13, 0.58] (got 0.7)")

    monkeypatch.setattr(session, "optimize", refuse)
    with pytest.raises(ConfigError):
        session.run(session.RunSpec(backend="analytic", minutes=1.0, out_dir=tmp_path / "run"))
    kept = sorted(p.name for p in (tmp_path / "run").iterdir())
    assert kept == [records.BREATHS, records.CONFIG, records.TRUTH]


def test_corrupt_records_are_named_in_the_error(tmp_path, capsys):
    out = tmp_path / "run"
    assert (
        main(["run", "--backend", "analytic", "--minutes", "3", "--quiet", "--out", str(out)]) == 0
    )
    (out / records.SUMMARY).write_text("{garbage")
    assert main(["plot", str(out), "--quiet"]) == 1
    assert f"cannot read '{out / records.SUMMARY}'" in capsys.readouterr().err
    (out / records.SUMMARY).unlink()
    lines = (out / records.BREATHS).read_text().splitlines(keepends=True)
    (out / records.BREATHS).write_text("".join([*lines[:2], "{cut\n", *lines[2:]]))
    with pytest.raises(RunError, match="line 3, is not a record"):
        list(records.read_records(out / records.BREATHS))


def test_a_warning_is_one_line_naming_the_command(tmp_path, capsys, monkeypatch):
    def warn_then_run(*args, **kwargs):
        warnings.warn("the cart's clock drifts", UserWarning, stacklevel=1)
        return {"p_final": 0.3}

    monkeypatch.setattr("bilo.commands.run.run", warn_then_run)
    argv = ["run", "--backend", "analytic", "--json", "--quiet", "--out", str(tmp_path / "r")]
    assert main(argv) == 0
    captured = capsys.readouterr()
    assert captured.err == "bilo run: warning: the cart's clock drifts\n"
    assert json.loads(captured.out) == {"p_final": 0.3}


def test_fifty_minute_run_under_two_seconds(tmp_path):
    t0 = time.perf_counter()
    proc = subprocess.run(
        [
            BILO,
            "run",
            "--backend",
            "analytic",
            "--minutes",
            "50",
            "--json",
            "--out",
            str(tmp_path / "r"),
        ],
        capture_output=True,
        text=True,
    )
    wall = time.perf_counter() - t0
    assert proc.returncode == 0, proc.stderr
    result = json.loads(proc.stdout)
    assert result["breaths"] > 800
    assert "%" in proc.stderr, "a progress bar on stderr"
    # The run itself (about 0.1 s here); the process's start and imports come on top, about 1 s
    # warm and up to 2 s on a fresh CI machine's cold disk.
    assert result["wall_s"] < 2.0
    assert wall < 6.0


def test_killed_run_keeps_every_breath(tmp_path):
    out = tmp_path / "long"
    argv = [
        BILO,
        "run",
        "--backend",
        "analytic",
        "--minutes",
        "1440",
        "--seed",
        "4",
        "--quiet",
        "--out",
        str(out),
    ]
    proc = subprocess.Popen(argv, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    path = out / records.BREATHS
    deadline = time.monotonic() + 30
    while time.monotonic() < deadline:
        if path.exists() and path.stat().st_size > 100_000:
            break
        time.sleep(0.01)
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    lines = path.read_text().splitlines(keepends=True)
    kept = list(records.read_records(path))
    assert len(kept) >= len(lines) - 1 > 200
    assert [r["breath"] for r in kept] == list(range(1, len(kept) + 1))
    # The breaths kept are exactly those of an uninterrupted run with the same seed.
    full = tmp_path / "full"
    subprocess.run([*argv[:-1], str(full)], check=True, stdout=subprocess.DEVNULL)
    again = list(records.read_records(full / records.BREATHS))
    assert not (out / records.SUMMARY).exists() and (full / records.SUMMARY).exists()
    assert again[: len(kept)] == kept


def test_sscm_command(tmp_path, capsys):
    r = _json(
        capsys,
        [
            "sscm",
            "--backend",
            "analytic",
            "--subject",
            "2",
            "--json",
            "--quiet",
            "--out",
            str(tmp_path / "s"),
        ],
    )
    keys = {
        "subject",
        "settings",
        "x_bar",
        "poly",
        "p_optimum",
        "depth_fraction",
        "tau_s",
        "standing_w_per_kg",
        "unpowered_w_per_kg",
    }
    assert keys <= set(r)
    assert len(r["settings"]) == 9 and r["settings"][0] == 0.58 and r["tau_s"] > 0
    exact = _json(capsys, ["sscm", "--backend", "analytic", "--subject", "2", "--exact", "--json"])
    assert exact["tau_s"] is None and exact["settings"] == [
        0.13,
        0.21,
        0.28,
        0.36,
        0.43,
        0.51,
        0.58,
    ]
    assert min(exact["x_grid"]) == pytest.approx(min(exact["x_bar"] + exact["x_grid"]))
    assert 0.10 < exact["depth_fraction"] < 0.30
    assert abs(r["p_optimum"] - exact["p_optimum"]) < 0.15


def test_the_exact_summary_tells_the_true_optimum_from_the_cubics(capsys) -> None:
    # With --exact `p_optimum` is the true optimum and the cubic's is `p_optimum_sscm`: a
    # landscape whose least cost the seven settings miss has the two apart (subject 0 of the sim).
    exact = _json(capsys, ["sscm", "--backend", "analytic", "--subject", "2", "--exact", "--json"])
    exact.update(p_optimum=0.428, p_optimum_sscm=0.13)
    text = sscm_summary(exact)
    assert "true optimum p = 0.428; cubic through these costs: optimum 0.130, depth" in text
    day = {**exact, "tau_s": 40.0, "tau_se_s": 5.0, "p_optimum": 0.3, "p_optimum_true": 0.428}
    assert "cubic optimum p = 0.300; depth" in sscm_summary(day)
    assert "true optimum 0.428" in sscm_summary(day)


def _study(capsys, out, *extra):
    argv = ["study", "--backend", "analytic", "--json", "--quiet", "--out", str(out), *extra]
    return _json(capsys, argv)


def test_study_is_the_same_whatever_the_workers(tmp_path, capsys):
    def study(workers, name):
        args = ("--subjects", "6", "--minutes", "20", "--workers", str(workers))
        return _study(capsys, tmp_path / name, *args)

    one, two = study(1, "one"), study(2, "two")
    keys = {
        "p_error_mean",
        "p_error_sd",
        "p_error_median",
        "reduction_optimal_mean",
        "reduction_final_mean",
        "tau_mean",
        "tau_sd",
        "wall_s",
    }
    assert keys <= set(one["results"]["koller"])
    assert [r["subject"] for r in one["per_run"]] == list(range(6))
    strip = lambda runs: [{k: v for k, v in r.items() if k not in TIMING} for r in runs]  # noqa: E731
    assert strip(one["per_run"]) == strip(two["per_run"])
    single = _json(
        capsys,
        [
            "run",
            "--backend",
            "analytic",
            "--subject",
            "4",
            "--minutes",
            "20",
            "--tau",
            repr(one["per_run"][4]["tau_s"]),
            "--json",
            "--quiet",
            "--out",
            str(tmp_path / "single"),
        ],
    )
    # A study row is that run with the SSCM day's tau, plus the SSCM day's figures.
    row = {k: v for k, v in one["per_run"][4].items() if k not in SSCM_DAY_KEYS}
    assert strip([single]) == strip([row])
    day = one["sscm_days"][4]
    assert one["per_run"][4]["p_error_sscm"] == pytest.approx(
        abs(single["p_final"] - day["p_optimum"])
    )
    assert (tmp_path / "one" / "study.json").exists()


def test_a_study_records_a_subject_that_fails_and_goes_on(tmp_path, monkeypatch):
    original = analytic.create

    def create(request):
        if request.subject == 1:
            raise RunError("subject 1 fell")
        return original(request)

    monkeypatch.setattr(analytic, "create", create)
    study = run_study(
        StudySpec(
            backend="analytic", subjects=3, minutes=10.0, workers=1, out_dir=tmp_path / "study"
        )
    )
    assert [r["subject"] for r in study["per_run"]] == [0, 1, 2]
    assert study["per_run"][1]["failed"] == study["sscm_days"][1]["failed"] == "subject 1 fell"
    assert "failed" not in study["per_run"][0] and "failed" not in study["per_run"][2]
    text = study_summary(study)
    assert "FAILED subject 1 (SSCM day): subject 1 fell" in text
    assert "FAILED subject 1 (run): subject 1 fell" in text


def test_a_subject_whose_sscm_day_failed_is_optimized_on_the_literature_tau(tmp_path, monkeypatch):
    original = study_module.sscm_day

    def sscm_day(backend, rng, out_dir):
        if backend.subject.index == 1:
            raise RunError("subject 1 fell")
        return original(backend, rng, out_dir)

    monkeypatch.setattr(study_module, "sscm_day", sscm_day)
    study = run_study(
        StudySpec(
            backend="analytic", subjects=2, minutes=5.0, workers=1, out_dir=tmp_path / "study"
        )
    )
    fitted, failed = study["per_run"]
    assert study["sscm_days"][1]["failed"] == "subject 1 fell" and "failed" not in failed
    # Not the subject's own tau, which no lab has: the literature's 42 s.
    assert failed["tau_s"] == 42.0 != failed["tau_true_s"]
    assert "tau_sscm_s" not in failed and fitted["tau_s"] == pytest.approx(
        np.clip(fitted["tau_sscm_s"], 20.0, 120.0)
    )


def _start_and_kill(argv, path, sig=signal.SIGKILL, size=100_000):
    proc = subprocess.Popen(argv, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 30
    while time.monotonic() < deadline and not (path.exists() and path.stat().st_size > size):
        time.sleep(0.01)
    proc.send_signal(sig)
    out, err = proc.communicate(timeout=30)
    return proc.returncode, out, err


def test_killed_run_resumes_from_its_records(tmp_path):
    out = tmp_path / "run"
    argv = [BILO, "run", "--backend", "analytic", "--minutes", "1440", "--quiet", "--out", str(out)]
    _start_and_kill(argv, out / records.BREATHS)
    before = list(records.read_records(out / records.BREATHS))
    proc = subprocess.run(
        [BILO, "run", "--resume", str(out), "--json", "--quiet"], capture_output=True, text=True
    )
    assert proc.returncode == 0, proc.stderr
    summary = json.loads(proc.stdout)
    after = list(records.read_records(out / records.BREATHS))
    assert after[: len(before)] == before
    assert [r["breath"] for r in after] == list(range(1, len(after) + 1))
    new = after[len(before)]
    assert new["resumed"] and new["i"] == 1 and new["t_s"] > before[-1]["t_s"]
    assert new["k"] == before[-1]["k"] and new["p_k"] == before[-1]["p_k"]
    assert summary["completed"] and summary["breaths"] == len(after)
    assert after[-1]["t_s"] <= 1440 * 60 < after[-1]["t_s"] + 15
    again = subprocess.run([BILO, "run", "--resume", str(out)], capture_output=True, text=True)
    assert again.returncode == 2 and "complete" in again.stderr


def test_ctrl_c_keeps_a_complete_record(tmp_path):
    out = tmp_path / "run"
    argv = [BILO, "run", "--backend", "analytic", "--minutes", "1440", "--quiet", "--out", str(out)]
    code, stdout, stderr = _start_and_kill(argv, out / records.BREATHS, sig=signal.SIGINT)
    assert code == 130 and stdout == "" and "interrupted" in stderr
    summary = json.loads((out / records.SUMMARY).read_text())
    kept = list(records.read_records(out / records.BREATHS))
    assert summary["completed"] is False and summary["breaths"] == len(kept) > 200
    assert summary["p_final"] == kept[-1]["p_k"]


def test_study_on_ray_matches_local(tmp_path, capsys):
    pytest.importorskip("ray")

    def study(executor, name):
        args = ("--subjects", "4", "--minutes", "10", "--executor", executor, "--workers", "2")
        return _study(capsys, tmp_path / name, *args)

    local, distributed = study("local", "local"), study("ray", "ray")
    strip = lambda runs: [{k: v for k, v in r.items() if k not in TIMING} for r in runs]  # noqa: E731
    assert strip(local["per_run"]) == strip(distributed["per_run"])
