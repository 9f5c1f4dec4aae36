"""One online optimization session from start to summary: what `bilo run` and each study run do.

Random streams: a session's seed and subject number give independent streams for the start
setting and the backend (breath timing, noise), so a study's run of subject 3 with seed 7 is
the same as `bilo run --subject 3 --seed 7`, whatever the number of workers.
"""

import platform
from collections.abc import Mapping
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from bilo import __version__, plugins, records
from bilo.backend import Backend, BackendRequest
from bilo.loop import optimize
from bilo.optimizers.base import Optimizer, OptimizerRequest
from bilo.optimizers.koller import KollerSettings
from bilo.progress import Progress
from bilo.validation import check_int, check_range

PARAMETERS = ("onset",)
LITERATURE_TAU_S = 42.0
_STREAM_START = 1
_STREAM_BACKEND = 2


@dataclass(frozen=True)
class RunSpec:
    """Everything that defines one session; validated on construction.

    Attributes:
        backend: backend name (entry point in ``bilo.backends``).
        subject: subject number.
        optimizer: optimizer name (entry point in ``bilo.optimizers``).
        minutes: session length.
        seed: random seed of this session.
        start: initial onset; None draws it uniformly within the optimizer's safety bounds.
        tau_s: the tau the optimizer's sensor model uses; None takes the subject's known tau
            (a simulation's truth, as if measured on an SSCM day) or the literature's 42 s.
        out_dir: the run's folder; None makes one under ``bilo-runs/``.
        optimizer_options: overrides of the optimizer's settings.
        backend_options: backend-specific options.
    """

    backend: str = "analytic"
    subject: int = 0
    optimizer: str = "koller"
    minutes: float = 50.0
    seed: int = 0
    start: float | None = None
    tau_s: float | None = None
    out_dir: Path | None = None
    optimizer_options: Mapping[str, Any] = field(default_factory=dict)
    backend_options: Mapping[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        check_int("subject", self.subject, 0, None)
        check_range("minutes", self.minutes, 0, 24 * 60, low_open=True)
        check_int("seed", self.seed, 0, None)
        if self.tau_s is not None:
            check_range("tau", self.tau_s, 5, 600)
        bounds = KollerSettings()
        if self.start is not None:
            check_range("start", self.start, bounds.p_min, bounds.p_max)


def run_label(spec: RunSpec, kind: str = "run") -> str:
    """The default folder name of a session: what it is, where, who and which seed."""
    return f"{kind}-{spec.backend}-s{spec.subject}-seed{spec.seed}"


def start_setting(spec: RunSpec) -> float:
    """The initial onset: given, or drawn within the safety bounds from the session's seed."""
    if spec.start is not None:
        return spec.start
    bounds = KollerSettings.from_options(
        {k: v for k, v in spec.optimizer_options.items() if k in ("p_min", "p_max")}
    )
    rng = np.random.default_rng([spec.seed, spec.subject, _STREAM_START])
    return float(rng.uniform(bounds.p_min, bounds.p_max))


def make_backend(spec: RunSpec) -> Backend:
    factory = plugins.load(plugins.BACKENDS, spec.backend)
    backend: Backend = factory(
        BackendRequest(
            subject=spec.subject,
            seed=(spec.seed, spec.subject, _STREAM_BACKEND),
            options=spec.backend_options,
        )
    )
    return backend


def make_optimizer(spec: RunSpec, backend: Backend, start: float) -> Optimizer:
    tau = spec.tau_s or backend.subject.tau_s or LITERATURE_TAU_S
    factory = plugins.load(plugins.OPTIMIZERS, spec.optimizer)
    optimizer: Optimizer = factory(
        OptimizerRequest(
            parameters=PARAMETERS,
            start=(start,),
            tau_s=tau,
            options=spec.optimizer_options,
            seed=spec.seed,
        )
    )
    return optimizer


def run(spec: RunSpec, progress: Progress | None = None) -> dict[str, Any]:
    """Run one session, writing its records, and return the summary of `interface.md`."""
    start = start_setting(spec)
    with make_backend(spec) as backend:
        optimizer = make_optimizer(spec, backend, start)
        out_dir = records.prepare_dir(spec.out_dir or records.default_dir(run_label(spec)))
        config = {
            "bilo_version": __version__,
            "python": platform.python_version(),
            "spec": {**asdict(spec), "out_dir": str(out_dir)},
            "p_start": start,
            "optimizer_settings": _settings_of(optimizer),
        }
        records.write_json(out_dir / records.CONFIG, config)
        with records.RecordWriter(out_dir / records.BREATHS) as writer:
            result = optimize(optimizer, backend, spec.minutes * 60.0, writer, progress)
        summary = _summary(spec, backend, optimizer, result.final[0], start, out_dir)
        summary.update(
            breaths=result.breaths,
            steps=result.steps,
            wall_s=result.wall_s,
            realtime_factor=result.simulated_s / result.wall_s if result.wall_s > 0 else None,
        )
    records.write_json(out_dir / records.SUMMARY, summary)
    return summary


def _settings_of(optimizer: Optimizer) -> dict[str, Any]:
    settings = getattr(optimizer, "settings", None)
    return asdict(settings) if settings is not None else {}


def _summary(
    spec: RunSpec, backend: Backend, optimizer: Optimizer, final: float, start: float, out: Path
) -> dict[str, Any]:
    truth = backend.subject.truth
    summary: dict[str, Any] = {
        "backend": spec.backend,
        "subject": spec.subject,
        "optimizer": spec.optimizer,
        "minutes": spec.minutes,
        "seed": spec.seed,
        "p_start": start,
        "p_final": float(final),
        "p_optimum": None if truth is None else truth.p_optimum,
        "p_error": None if truth is None else abs(float(final) - truth.p_optimum),
        "tau_s": _settings_of(optimizer).get("tau_s"),
        "tau_true_s": backend.subject.tau_s,
        "reduction_optimal_pct": None if truth is None else truth.possible_reduction_pct(),
        "reduction_final_pct": None if truth is None else truth.reduction_pct(float(final)),
        "out_dir": str(out),
    }
    return summary
