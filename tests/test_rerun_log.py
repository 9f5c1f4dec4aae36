import json

import numpy as np
import pytest
import rerun as rr

from bilo import records
from bilo.cli import main


def test_run_recording_reads_back_equal_to_the_records(tmp_path, read_rrd):
    rrd = tmp_path / "run.rrd"
    assert (
        main(
            [
                "run",
                "--backend",
                "analytic",
                "--subject",
                "6",
                "--minutes",
                "20",
                "--quiet",
                "--out",
                str(tmp_path / "run"),
                "--rerun",
                str(rrd),
            ]
        )
        == 0
    )
    rows = list(records.read_records(tmp_path / "run" / records.BREATHS))
    got = read_rrd(rrd)
    for entity, key in (
        ("/breaths/measured", "y"),
        ("/setting/p_i", "p_i"),
        ("/setting/p_k", "p_k"),
    ):
        times, values = got[entity]
        order = np.argsort(times, kind="stable")
        assert len(times) == len(rows)
        np.testing.assert_allclose(np.array(times)[order], [r["t_s"] for r in rows], atol=1e-6)
        np.testing.assert_array_equal(np.array(values)[order], [r[key] for r in rows])
    evaluations = [r for r in rows if r["evaluated"]]
    assert len(got["/fits/w_1"][0]) == len(evaluations) > 0
    np.testing.assert_array_equal(
        sorted(got["/fits/w_1"][1]), sorted(r["w_1"] for r in evaluations)
    )
    assert len(got["/events"][1]) == len(evaluations)
    assert len(got["/breaths/model_estimate"][0]) == sum(r["window_breaths"] for r in evaluations)
    truth = json.loads((tmp_path / "run" / records.TRUTH).read_text())
    assert got["/setting/p_optimum"][1][0] == pytest.approx(truth["p_optimum"])
    assert len(got["/cost/instantaneous"][0]) == len(rows)


def test_sscm_recording(tmp_path, read_rrd):
    rrd = tmp_path / "sscm.rrd"
    assert (
        main(
            [
                "sscm",
                "--backend",
                "analytic",
                "--subject",
                "2",
                "--quiet",
                "--out",
                str(tmp_path / "s"),
                "--rerun",
                str(rrd),
            ]
        )
        == 0
    )
    rows = list(records.read_records(tmp_path / "s" / records.BREATHS))
    got = read_rrd(rrd)
    assert len(got["/breaths/measured"][0]) == len(rows)
    assert len(got["/sscm/condition_mean"][0]) == len(rows)
    assert [line.split(":")[0] for line in got["/events"][1]] == [
        f"condition {k}" for k in range(1, 12)
    ]
    static = {c.entity_path for c in rr.chunk.RrdReader(rrd).stream() if c.is_static}
    assert {"/sscm/landscape/means", "/sscm/landscape/cubic", "/sscm/landscape/truth"} <= static
