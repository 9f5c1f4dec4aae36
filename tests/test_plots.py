import pytest

from bilo.cli import main

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


def _ok(argv):
    assert main([*argv, "--quiet"]) == 0


def _pngs(paths):
    for path in paths:
        data = path.read_bytes()
        assert data.startswith(PNG_MAGIC) and len(data) > 20_000, path


def test_run_sscm_and_study_figures(tmp_path, capsys):
    _ok(["run", "--backend", "analytic", "--subject", "6", "--out", str(tmp_path / "run")])
    _ok(["plot", str(tmp_path / "run")])
    _pngs([tmp_path / "run" / "breaths.png", tmp_path / "run" / "fits.png"])
    _ok(["sscm", "--backend", "analytic", "--subject", "6", "--out", str(tmp_path / "sscm")])
    _ok(["plot", str(tmp_path / "sscm")])
    _pngs([tmp_path / "sscm" / "sscm_costs.png", tmp_path / "sscm" / "sscm_breaths.png"])
    _ok(
        [
            "study",
            "--backend",
            "analytic",
            "--subjects",
            "3",
            "--minutes",
            "20",
            "--out",
            str(tmp_path / "study"),
        ]
    )
    _ok(["plot", str(tmp_path / "study")])
    _pngs([tmp_path / "study" / "study_error.png"])
    assert "fits.png" in capsys.readouterr().out


@pytest.mark.parametrize(
    ("name", "message"),
    [("", "holds no run, SSCM day or study records"), ("missing", "is not a folder")],
)
def test_plot_refuses_what_is_not_a_record(tmp_path, capsys, name, message):
    assert main(["plot", str(tmp_path / name)]) == 2
    assert message in capsys.readouterr().err
