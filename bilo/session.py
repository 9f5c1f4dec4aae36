"""One online optimization session from start to summary: what `bilo run` and each study run do.

Random streams: a session's seed and subject number give independent streams for the start
setting and the backend (breath timing, noise), so a study's run of subject 3 with seed 7 is
the same as `bilo run --subject 3 --seed 7`, whatever the number of workers.
"""

import os
import platform
import time
from collections.abc import Mapping
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from bilo import __version__, plugins, records
from bilo.backend import Backend, BackendRequest
from bilo.errors import ConfigError, RunError
from bilo.loop import Resume, optimize
from bilo.metrics import session_metrics
from bilo.optimizers.base import Optimizer, OptimizerRequest
from bilo.optimizers.windowed import Bounds
from bilo.parameters import parameter_set
from bilo.progress import Progress
from bilo.sscm import minimum, noise_free_cubic
from bilo.validation import check_int, check_range

#: What a session optimizes unless told otherwise: the seed's onset.
PARAMETERS = ("onset",)
LITERATURE_TAU_S = 42.0
_STREAM_START = 1
_STREAM_BACKEND = 2
#: The backend's streams on an SSCM day: another day, other breaths and noise than a session's.
STREAM_SSCM = 4


@dataclass(frozen=True)
class RunSpec:
    """Everything that defines one session; validated on construction.

    Attributes:
        backend: backend name (entry point in ``bilo.backends``).
        subject: subject number.
        optimizer: optimizer name (entry point in ``bilo.optimizers``).
        minutes: session length.
        seed: random seed of this session.
        start: initial onset; None draws it uniformly within the optimizer's safety bounds (the
            other parameters' starts are always drawn within their bounds).
        tau_s: the tau the optimizer's sensor model uses; None takes the subject's known tau
            (a simulation's truth, as if measured on an SSCM day) or the literature's 42 s.
        out_dir: the run's folder; None makes one under ``bilo-runs/``.
        optimizer_options: overrides of the optimizer's settings.
        backend_options: backend-specific options.
        parameters: the shaping parameters optimized (`bilo.parameters`); the others keep the
            device's default behaviour.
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
    parameters: tuple[str, ...] = PARAMETERS

    def __post_init__(self) -> None:
        object.__setattr__(self, "parameters", parameter_set(self.parameters))
        if self.parameters[0] != "onset":
            raise ConfigError(
                "parameters must include the onset: the device has no default onset "
                f"(got {list(self.parameters)})"
            )
        check_int("subject", self.subject, 0, None)
        check_range("minutes", self.minutes, 0, 24 * 60, low_open=True)
        check_int("seed", self.seed, 0, None)
        if self.tau_s is not None:
            check_range("tau", self.tau_s, 5, 600)
        if self.start is not None:
            bounds = search_bounds(self)
            check_range("start", self.start, bounds.low[0], bounds.high[0])


def run_label(spec: RunSpec, kind: str = "run") -> str:
    """The default folder name of a session: what it is, where, who and which seed."""
    return f"{kind}-{spec.backend}-s{spec.subject}-seed{spec.seed}"


def search_bounds(spec: RunSpec) -> Bounds:
    """The bounds on the recommendation: the defaults, unless the optimizer options override
    them (p_min, p_max for the onset, as for the seed's optimizer; end_min, end_max)."""
    return Bounds.of(spec.parameters, spec.optimizer_options)


def start_setting(spec: RunSpec) -> tuple[float, ...]:
    """The initial setting, drawn within the search bounds from the session's seed (the onset
    given by `spec.start` if set)."""
    rng = np.random.default_rng([spec.seed, spec.subject, _STREAM_START])
    bounds = search_bounds(spec)
    # One value per parameter; with one parameter the very draw of earlier releases.
    start = [float(v) for v in rng.uniform(bounds.low, bounds.high)]
    if spec.start is not None:
        start[0] = spec.start
    return tuple(start)


def make_backend(
    spec: RunSpec, record_dir: Path | None = None, stream: int = _STREAM_BACKEND
) -> Backend:
    """The backend of a session (its random streams fixed by the seed, subject and `stream`)."""
    factory = plugins.load(plugins.BACKENDS, spec.backend)
    backend: Backend = factory(
        BackendRequest(
            subject=spec.subject,
            seed=(spec.seed, spec.subject, stream),
            options=spec.backend_options,
            record_dir=record_dir,
            parameters=spec.parameters,
        )
    )
    return backend


def make_optimizer(spec: RunSpec, start: tuple[float, ...], tau_s: float | None) -> Optimizer:
    """The session's optimizer; its sensor model uses `spec.tau_s`, else `tau_s`, else 42 s."""
    factory = plugins.load(plugins.OPTIMIZERS, spec.optimizer)
    optimizer: Optimizer = factory(
        OptimizerRequest(
            parameters=spec.parameters,
            start=start,
            tau_s=spec.tau_s or tau_s or LITERATURE_TAU_S,
            options=spec.optimizer_options,
            seed=spec.seed,
        )
    )
    return optimizer


@dataclass(frozen=True)
class RerunTarget:
    """Where a session's rerun recording goes: a file, a spawned viewer, or both; `rates`
    are the backend's sampling rates by name (`bilo.backend.Backend.record`)."""

    path: Path | None = None
    spawn: bool = False
    rates: Mapping[str, float] = field(default_factory=dict)

    def __post_init__(self) -> None:
        # Checked before the run's folder exists: the recorder opens the file only once the
        # backend is up, and a path it cannot write would stop the run with its records begun.
        if self.path is None:
            return
        folder = self.path.parent
        if self.path.is_dir():
            raise ConfigError(f"--rerun {str(self.path)!r} is a folder; give a file (FILE.rrd)")
        if not folder.is_dir():
            raise ConfigError(
                f"--rerun {str(self.path)!r}: no folder {str(folder)!r} to write it in"
            )
        if not os.access(folder, os.W_OK):
            raise ConfigError(f"--rerun {str(self.path)!r}: folder {str(folder)!r} is not writable")


def run(
    spec: RunSpec, progress: Progress | None = None, rerun: RerunTarget | None = None
) -> dict[str, Any]:
    """Run one session, writing its records, and return the summary of `interface.md`."""
    start = start_setting(spec)
    # A bad optimizer or backend name fails before any folder exists; the backend's options are
    # checked as it is built, in its folder (a rig's backend writes its raw logs there).
    make_optimizer(spec, start, None)
    plugins.load(plugins.BACKENDS, spec.backend)
    out_dir = records.prepare_dir(spec.out_dir or records.default_dir(run_label(spec)))
    spec = replace(spec, out_dir=out_dir)
    config = {
        "bilo_version": __version__,
        "python": platform.python_version(),
        "spec": {**asdict(spec), "out_dir": str(out_dir)},
        "p_start": start[0],
        "start": list(start),
    }
    records.write_json(out_dir / records.CONFIG, config)
    try:
        return _drive(spec, start, progress, replay=[], rerun=rerun)
    except ConfigError:
        # Refused before a breath was measured (a backend option): the corrected command may use
        # the same folder.
        records.discard_unmeasured(out_dir)
        raise


def resume(
    out_dir: Path,
    backend_options: Mapping[str, Any],
    progress: Progress | None = None,
    rerun: RerunTarget | None = None,
) -> dict[str, Any]:
    """Continue an interrupted session from its folder.

    The optimizer is rebuilt by replaying the recorded breaths through it; its state after the
    replay must equal the state recorded with the last breath. `backend_options` override the
    recorded ones (a rig's serial device may have a new name after reconnecting).
    """
    config_path = out_dir / records.CONFIG
    if not config_path.exists():
        raise ConfigError(f"--resume {str(out_dir)!r}: no {records.CONFIG} there")
    summary = out_dir / records.SUMMARY
    if summary.exists() and records.read_json(summary).get("completed"):
        raise ConfigError(f"--resume {str(out_dir)!r}: that session is complete")
    config = records.read_json(config_path)
    recorded = dict(config["spec"])
    recorded["out_dir"] = out_dir
    recorded["backend_options"] = {**recorded["backend_options"], **backend_options}
    recorded["parameters"] = tuple(recorded.get("parameters", PARAMETERS))
    spec = RunSpec(**recorded)
    rows = list(records.read_records(out_dir / records.BREATHS))
    start = tuple(float(v) for v in config.get("start", [config["p_start"]]))
    return _drive(spec, start, progress, replay=rows, rerun=rerun)


def _replay(optimizer: Optimizer, rows: list[dict[str, Any]]) -> None:
    for row in rows:
        if row["resumed"]:
            optimizer.interrupted()
        optimizer.ask()
        optimizer.tell(np.atleast_1d(np.asarray(row["p_i"], dtype=float)), row["h_s"], row["y"])
    if rows:
        state = optimizer.state()
        mismatch = {k: (rows[-1].get(k), v) for k, v in state.items() if rows[-1].get(k) != v}
        if mismatch:
            raise RunError(f"the records do not replay to their recorded state: {mismatch}")


def _drive(
    spec: RunSpec,
    start: tuple[float, ...],
    progress: Progress | None,
    replay: list[dict[str, Any]],
    rerun: RerunTarget | None = None,
) -> dict[str, Any]:
    out_dir = spec.out_dir
    assert out_dir is not None
    wall0 = time.perf_counter()
    with make_backend(spec, record_dir=out_dir) as backend:
        optimizer = make_optimizer(spec, start, backend.subject.tau_s)
        _replay(optimizer, replay)
        point = None
        if replay:
            first, last = replay[0], replay[-1]
            point = Resume(
                last_t_s=last["t_s"],
                last_backend_t_s=last["t_backend_s"],
                origin_backend_s=first["t_backend_s"] - first["t_s"],
            )
        summary = _summary(spec, backend, optimizer, start)
        truth = None if backend.subject.truth is None else backend.subject.truth.to_json()
        if truth is not None:
            records.write_json(out_dir / records.TRUTH, truth)
        observers = []
        backend_recording = None
        if rerun is not None:
            from bilo.rerun_log import RunRecorder, open_stream  # rerun only when recording

            stream = open_stream(rerun.path, rerun.spawn, name=out_dir.name)
            backend_recording = backend.record(stream, rerun.rates)
            tau = summary["tau_s"] or LITERATURE_TAU_S
            observers.append(RunRecorder(stream, tau, truth, spec.parameters))
        with records.RecordWriter(out_dir / records.BREATHS) as writer:
            writer.count = len(replay)
            try:
                result = optimize(
                    optimizer,
                    backend,
                    spec.minutes * 60.0,
                    writer,
                    progress,
                    resume=point,
                    observers=observers,
                )
            except (RunError, KeyboardInterrupt) as exc:
                summary.update(_outcome(backend, optimizer, writer.count, wall0, None))
                summary.update(completed=False, stopped=str(exc) or type(exc).__name__)
                records.write_json(out_dir / records.SUMMARY, summary)
                raise
            finally:
                # The backend's own recording goes out before the run's closes the stream.
                if backend_recording is not None:
                    backend_recording.flush()
                for observer in observers:
                    observer.close()
    summary.update(_outcome(backend, optimizer, result.breaths, wall0, result.simulated_s))
    rows = list(records.read_records(out_dir / records.BREATHS))
    summary.update(session_metrics(rows, backend.subject.truth))
    summary["completed"] = True
    records.write_json(out_dir / records.SUMMARY, summary)
    return summary


def _outcome(
    backend: Backend, optimizer: Optimizer, breaths: int, wall0: float, simulated_s: float | None
) -> dict[str, Any]:
    """The keys of a session's summary that say how it went."""
    wall = time.perf_counter() - wall0
    final = optimizer.recommendation
    truth = backend.subject.truth
    return {
        "p_final": float(final[0]),
        "p_error": None if truth is None else abs(float(final[0]) - truth.p_optimum),
        "setting_final": _named(optimizer.parameters, final),
        "setting_error": None
        if truth is None
        else float(np.linalg.norm(final - np.asarray(truth.optimum))),
        "reduction_final_pct": None if truth is None else truth.reduction_pct(final),
        "breaths": breaths,
        "steps": optimizer.steps,
        **optimizer.outcome(),
        "wall_s": wall,
        "realtime_factor": simulated_s / wall if simulated_s is not None and wall > 0 else None,
    }


def _named(parameters: tuple[str, ...], values: Any) -> dict[str, float]:
    return {name: float(v) for name, v in zip(parameters, values, strict=True)}


def _summary(
    spec: RunSpec, backend: Backend, optimizer: Optimizer, start: tuple[float, ...]
) -> dict[str, Any]:
    """The keys of a session's summary that do not depend on how it went.

    The ``p_*`` keys are the onset's (the seed's p); ``setting_*`` hold every parameter.
    """
    truth = backend.subject.truth
    one = spec.parameters == PARAMETERS
    return {
        "backend": spec.backend,
        "subject": spec.subject,
        "optimizer": spec.optimizer,
        "minutes": spec.minutes,
        "seed": spec.seed,
        "parameters": list(spec.parameters),
        "p_start": start[0],
        "setting_start": _named(spec.parameters, start),
        "p_optimum": None if truth is None else truth.p_optimum,
        "setting_optimum": None if truth is None else _named(truth.parameters, truth.optimum),
        # What a noise-free SSCM day would call the optimum: the cubic through the true costs
        # (the SSCM protocol measures the onset alone).
        "p_optimum_sscm": None if truth is None or not one else minimum(noise_free_cubic(truth)),
        # The tau of the optimizer's sensor model, as `make_optimizer` chose it.
        "tau_s": spec.tau_s or backend.subject.tau_s or LITERATURE_TAU_S,
        "tau_true_s": backend.subject.tau_s,
        "reduction_optimal_pct": None if truth is None else truth.possible_reduction_pct(),
        "out_dir": str(spec.out_dir),
    }
