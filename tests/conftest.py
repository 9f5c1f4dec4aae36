"""Shared fixtures.

The tests of package `sim` live in `tests/simulation/`: a folder named `tests/sim` would shadow
the package on the sys.path pytest builds (as a namespace package without its `__init__`).
"""

from pathlib import Path

import numpy as np
import pytest
import rerun as rr

from bilo import loop, records, sscm
from bilo.backends.analytic import AnalyticBackend, AnalyticSubject
from bilo.breath import BreathSettings


@pytest.fixture
def sscm_day(tmp_path: Path):
    """Run the SSCM protocol on an analytic subject, its noise SD divided by `snr_scale`."""

    def run(subject: int, seed: int, snr_scale: float = 1.0):
        s = AnalyticSubject.draw(subject)
        breathing = BreathSettings(tau_s=s.tau_s, noise_sd=s.noise_sd / snr_scale)
        backend = AnalyticBackend(s, np.random.default_rng(seed), breathing)
        plan = sscm.schedule(np.random.default_rng(seed))
        with records.RecordWriter(tmp_path / f"sscm-{subject}-{seed}.jsonl") as writer:
            data = loop.run_protocol(backend, plan, writer)
        return s, plan, data

    return run


def _rrd_entities(path: Path) -> dict[str, tuple[list[float], list]]:
    """{entity: (times in s, values)} of the scalar, text and translation columns of an .rrd."""
    out: dict[str, tuple[list[float], list]] = {}
    for chunk in rr.chunk.RrdReader(path).stream():
        if chunk.is_static:
            continue
        batch = chunk.to_record_batch()
        suffixes = (":scalars", ":text", ":translation")
        value_col = next((n for n in batch.schema.names if n.endswith(suffixes)), None)
        if value_col is None:
            continue
        nanoseconds = batch.column("session_time").cast("int64").to_numpy()
        times = list(nanoseconds * 1e-9)
        values = batch.column(value_col).to_pylist()
        if not value_col.endswith(":translation"):
            values = [v[0] if isinstance(v, list) else v for v in values]
        t0, v0 = out.get(chunk.entity_path, ([], []))
        out[chunk.entity_path] = (t0 + times, v0 + values)
    return out


@pytest.fixture
def read_rrd():
    """Read an .rrd file back with rerun's own reader: ``read_rrd(path) -> {entity: (t, v)}``."""
    return _rrd_entities
