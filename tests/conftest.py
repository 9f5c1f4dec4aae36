"""Shared fixtures."""

from pathlib import Path

import numpy as np
import pytest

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
