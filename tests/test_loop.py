import json
import os
import signal

import numpy as np
import pytest

from bilo import records
from bilo.backend import BackendRequest
from bilo.backends.analytic import create
from bilo.errors import ConfigError, RunError
from bilo.loop import optimize
from bilo.optimizers.koller import KollerOptimizer, KollerSettings


def _run(tmp_path, minutes=50.0, seed=0):
    backend = create(BackendRequest(subject=0, seed=seed))
    opt = KollerOptimizer(KollerSettings(tau_s=backend.subject.tau_s), p_start=0.45)
    with records.RecordWriter(tmp_path / records.BREATHS) as writer:
        result = optimize(opt, backend, minutes * 60.0, writer)
    return result, list(records.read_records(tmp_path / records.BREATHS))


def test_every_breath_is_recorded_until_t_end(tmp_path):
    result, rows = _run(tmp_path)
    assert len(rows) == result.breaths > 800
    assert [r["breath"] for r in rows] == list(range(1, len(rows) + 1))
    t = np.array([r["t_s"] for r in rows])
    assert np.all(np.diff(t) > 0) and t[-1] <= 3000.0 and t[-1] > 3000.0 - 15.0
    np.testing.assert_allclose(np.diff(t), [r["h_s"] for r in rows[1:]], atol=1e-9)
    assert len({tuple(r) for r in rows}) == 1, "every record has the same fields"
    for key in ("t_s", "h_s", "y", "p_i", "p_k", "k", "f", "n_f", "w_1", "lambda_1"):
        assert key in rows[0]


def test_records_show_the_decisions(tmp_path):
    result, rows = _run(tmp_path)
    evaluated = [r for r in rows if r["evaluated"]]
    assert evaluated and all(r["w_1"] is not None for r in evaluated)
    assert all(r["w_1"] is None for r in rows if not r["evaluated"])
    first = evaluated[0]
    assert first["breath"] == 90 and first["window_breaths"] == 90
    assert sum(bool(r["passed"]) for r in evaluated) == result.steps
    assert rows[-1]["p_k"] == pytest.approx(result.final[0])
    assert {round(r["p_i"] - r["p_k"], 9) for r in rows[:89]} <= {-0.08, 0.0, 0.08}


def test_partial_last_line_is_skipped(tmp_path):
    path = tmp_path / "b.jsonl"
    path.write_text(json.dumps({"i": 1}) + "\n" + '{"i": 2, "t_')
    assert list(records.read_records(path)) == [{"i": 1}]


def test_prepare_dir_refuses_a_used_folder(tmp_path):
    (tmp_path / "x").mkdir()
    (tmp_path / "x" / "breaths.jsonl").write_text("")
    with pytest.raises(ConfigError, match="not empty"):
        records.prepare_dir(tmp_path / "x")
    assert records.prepare_dir(tmp_path / "new" / "run").is_dir()


def test_an_optimizer_may_not_overwrite_the_loops_fields(tmp_path):
    class Clashing(KollerOptimizer):
        def state(self):
            return {**super().state(), "y": 0.0}

    backend = create(BackendRequest(subject=0, seed=0))
    opt = Clashing(KollerSettings(), p_start=0.3)
    with records.RecordWriter(tmp_path / "b.jsonl") as writer, pytest.raises(RunError, match="'y'"):
        optimize(opt, backend, 60.0, writer)


def test_ctrl_c_during_a_breath_waits_until_it_is_recorded(tmp_path):
    class InterruptedWhileTelling(KollerOptimizer):
        told = 0

        def tell(self, setting, h_s, y):
            self.told += 1
            if self.told == 50:
                os.kill(os.getpid(), signal.SIGINT)  # arrives in the middle of the breath
            return super().tell(setting, h_s, y)

    backend = create(BackendRequest(subject=0, seed=0))
    opt = InterruptedWhileTelling(KollerSettings(), p_start=0.3)
    # Not always Python's default handler: a process started in the background ignores SIGINT.
    before = signal.getsignal(signal.SIGINT)
    with records.RecordWriter(tmp_path / "b.jsonl") as writer, pytest.raises(KeyboardInterrupt):
        optimize(opt, backend, 3000.0, writer)
    rows = list(records.read_records(tmp_path / "b.jsonl"))
    assert len(rows) == opt.told == 50 == writer.count
    assert signal.getsignal(signal.SIGINT) is before
