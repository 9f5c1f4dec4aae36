"""Studies: many seeded sessions (subjects x optimizers) in parallel, summarised like Table II.

As in the seed's validation study, each subject first has an SSCM day (unless ``sscm`` is off):
the protocol breath by breath, whose fitted tau the subject's optimizations then use, and whose
cubic optimum is the lab's ground truth beside the simulation's true optimum. Every run of a
study is exactly the `bilo run` of the same subject and seed (with ``--tau`` set to the SSCM
day's), every SSCM day the `bilo sscm` of the same subject and seed, and their records are kept
under the study's folder, so any row can be inspected or re-run alone. Runs are independent, so
they spread over local processes or a Ray cluster; the order of results never depends on which
worker finished first.
"""

import os
import time
from collections.abc import Callable, Mapping, Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, TypeGuard

import numpy as np

from bilo import plugins, records
from bilo.errors import ConfigError, RunError
from bilo.mapping import schedule_rng, sscm_day
from bilo.optimizers.base import OptimizerRequest
from bilo.optimizers.windowed import Bounds
from bilo.progress import Progress
from bilo.session import LITERATURE_TAU_S, PARAMETERS, STREAM_SSCM, RunSpec, make_backend, run
from bilo.validation import check_int, check_range

EXECUTORS = ("local", "ray")


@dataclass(frozen=True)
class StudySpec:
    """A study: which subjects, optimizers and backend, and how to spread the work.

    Attributes:
        backend: backend name.
        subjects: number of subjects (0 ... subjects - 1).
        optimizers: optimizer names; each runs on every subject with the same seed.
        minutes: session length.
        seed: the seed of every run (runs differ by subject).
        workers: local processes (default: the machine's cores).
        out_dir: the study's folder; None makes one under ``bilo-runs/``.
        executor: how runs are spread: ``local`` processes.
        optimizer_options: overrides of the optimizers' settings, the same for every run.
        backend_options: the backend's options, the same for every run.
        sscm: an SSCM day per subject first, its fitted tau used by the optimizers.
        parameters: the shaping parameters optimized (`bilo.parameters`). The SSCM day
            measures the onset alone: with more parameters it gives the runs their tau, and its
            optimum is no ground truth for them (no ``p_error_sscm``).
    """

    backend: str = "analytic"
    subjects: int = 8
    optimizers: tuple[str, ...] = ("koller",)
    minutes: float = 50.0
    seed: int = 0
    workers: int | None = None
    out_dir: Path | None = None
    executor: str = "local"
    optimizer_options: Mapping[str, Any] = field(default_factory=dict)
    backend_options: Mapping[str, Any] = field(default_factory=dict)
    sscm: bool = True
    parameters: tuple[str, ...] = PARAMETERS

    def __post_init__(self) -> None:
        check_int("subjects", self.subjects, 1, 100_000)
        # The same checks as every run's, before any worker starts.
        parameters = RunSpec(parameters=self.parameters).parameters
        object.__setattr__(self, "parameters", parameters)
        check_range("minutes", self.minutes, 0, 24 * 60, low_open=True)
        if self.workers is not None:
            check_int("workers", self.workers, 1, 1024)
        if self.executor not in EXECUTORS:
            raise ConfigError(f"executor must be one of {EXECUTORS} (got {self.executor!r})")
        # Each optimizer's runs go to a folder of its name and a column of its name.
        repeated = sorted({n for n in self.optimizers if self.optimizers.count(n) > 1})
        if repeated:
            raise ConfigError(f"optimizers must differ (named twice: {', '.join(repeated)})")
        plugins.load(plugins.BACKENDS, self.backend)
        # Fail before any worker starts: each optimizer is built once with the study's options.
        bounds = Bounds.of(parameters, self.optimizer_options)
        middle = tuple(float(v) for v in (bounds.low + bounds.high) / 2)
        for name in self.optimizers:
            plugins.load(plugins.OPTIMIZERS, name)(
                OptimizerRequest(parameters, middle, LITERATURE_TAU_S, self.optimizer_options)
            )


Task = Callable[[RunSpec], dict[str, Any]]
# At SNR 4 an SSCM day's tau fit is sometimes absurd (a few seconds, or minutes). Eq. 1 needs tau
# longer than a breath, and no lab would drive an optimizer with such a tau: the one used is the
# fit clipped to what walking adults show (the seed's 47.8 +- 12.4 s, about +-2.5 SD, rounded
# out), and both are recorded.
PLAUSIBLE_TAU_S = (20.0, 120.0)


def _failed(spec: RunSpec, error: RunError) -> dict[str, Any]:
    """The row of a run or SSCM day that failed (a simulated subject fell, a rig fault)."""
    return {
        "subject": spec.subject,
        "optimizer": spec.optimizer,
        "seed": spec.seed,
        "completed": False,
        "failed": str(error),
        "out_dir": str(spec.out_dir),
    }


def _run_quietly(spec: RunSpec) -> dict[str, Any]:
    try:
        return run(spec, progress=None)
    except RunError as error:
        return _failed(spec, error)


def _sscm_quietly(spec: RunSpec) -> dict[str, Any]:
    """One subject's SSCM day (exactly `bilo sscm --subject N --seed S --out DIR`)."""
    assert spec.out_dir is not None
    out_dir = records.prepare_dir(spec.out_dir)
    try:
        with make_backend(spec, stream=STREAM_SSCM) as backend:
            day = sscm_day(backend, schedule_rng(spec.seed, spec.subject), out_dir)
    except RunError as error:
        return _failed(spec, error)
    return {
        "subject": spec.subject,
        "tau_s": day["tau_s"],
        "p_optimum": day["p_optimum"],
        "depth_fraction": day["depth_fraction"],
        "out_dir": str(out_dir),
    }


def _map(
    task: Task, specs: Sequence[RunSpec], workers: int, on_done: Callable[[int], None]
) -> list[dict[str, Any]]:
    """Run `task` on every spec, in local worker processes when there is more than one worker."""
    results: list[dict[str, Any] | None] = [None] * len(specs)
    if workers == 1:
        for index, spec in enumerate(specs):
            results[index] = task(spec)
            on_done(index + 1)
    else:
        with ProcessPoolExecutor(max_workers=workers) as pool:
            futures = {pool.submit(task, spec): k for k, spec in enumerate(specs)}
            for done, future in enumerate(as_completed(futures), start=1):
                results[futures[future]] = future.result()
                on_done(done)
    return [r for r in results if r is not None]


def _map_ray(
    task: Task, specs: Sequence[RunSpec], workers: int | None, on_done: Callable[[int], None]
) -> list[dict[str, Any]]:
    """Run every spec as a Ray task: on the cluster at ``RAY_ADDRESS``, else on a local one.

    Every run writes its records to its own folder, which must be on storage that the
    workers share with this process (on one machine it is).
    """
    try:
        import ray
    except ImportError:
        raise ConfigError("--executor ray needs Ray: pip install 'bilo[ray]'") from None
    started = not ray.is_initialized()
    if started:
        address = os.environ.get("RAY_ADDRESS")
        ray.init(
            address=address,
            num_cpus=None if address else workers,
            log_to_driver=False,
            include_dashboard=False,
        )
    results: list[dict[str, Any] | None] = [None] * len(specs)
    try:
        remote = ray.remote(task)
        pending = {remote.remote(spec): k for k, spec in enumerate(specs)}
        done = 0
        while pending:
            ready, _ = ray.wait(list(pending), num_returns=1)
            for ref in ready:
                results[pending.pop(ref)] = ray.get(ref)
                done += 1
                on_done(done)
    finally:
        if started:
            ray.shutdown()
    return [r for r in results if r is not None]


def aggregate(per_run: Sequence[dict[str, Any]]) -> dict[str, float | None]:
    """Table II's figures over a list of run summaries."""

    def values(key: str) -> np.ndarray:
        return np.array([r[key] for r in per_run if r.get(key) is not None], dtype=float)

    def mean(key: str) -> float | None:
        v = values(key)
        return float(v.mean()) if v.size else None

    def sd(key: str) -> float | None:
        v = values(key)
        return float(v.std(ddof=1)) if v.size > 1 else None

    def median(key: str) -> float | None:
        v = values(key)
        return float(np.median(v)) if v.size else None

    completed = [r for r in per_run if "failed" not in r and r.get("p_optimum") is not None]
    times = [r["time_to_within_005_min"] for r in completed]
    reached = [t for t in times if t is not None]
    # A run that never came within 0.05 took longer than any that did: it sorts last.
    ranked = sorted(reached) + [float("inf")] * (len(times) - len(reached))
    median_time = float(np.median(ranked)) if ranked else None
    return {
        "runs": len(per_run),
        "failed": sum(1 for r in per_run if "failed" in r),
        "p_error_mean": mean("p_error"),
        "p_error_sd": sd("p_error"),
        "p_error_median": median("p_error"),
        "setting_error_mean": mean("setting_error"),
        "setting_error_sd": sd("setting_error"),
        "setting_error_median": median("setting_error"),
        "p_error_sscm_mean": mean("p_error_sscm"),
        "p_error_sscm_sd": sd("p_error_sscm"),
        "reduction_optimal_mean": mean("reduction_optimal_pct"),
        "reduction_final_mean": mean("reduction_final_pct"),
        "tau_mean": mean("tau_s"),
        "tau_sd": sd("tau_s"),
        "time_to_within_005_median_min": (
            median_time if median_time is not None and np.isfinite(median_time) else None
        ),
        "reached_within_005_fraction": len(reached) / len(times) if times else None,
        "regret_mean_j_per_kg": mean("regret_j_per_kg"),
        "moved_fraction": (
            sum(1 for r in completed if r["steps"] > 0) / len(completed) if completed else None
        ),
        "nearer_fraction": (
            sum(1 for r in completed if _ended_nearer(r)) / len(completed) if completed else None
        ),
        "tau_true_mean": mean("tau_true_s"),
        "tau_true_sd": sd("tau_true_s"),
    }


def _ended_nearer(run: Mapping[str, Any]) -> bool:
    """Whether a run's final setting is nearer the true optimum than its start (distances in
    stride phase over every parameter, as `setting_error`)."""
    optimum = np.array(list(run["setting_optimum"].values()))
    start = np.array(list(run["setting_start"].values()))
    return bool(run["setting_error"] < np.linalg.norm(start - optimum))


def _fitted(day: dict[str, Any] | None) -> TypeGuard[dict[str, Any]]:
    """Whether an SSCM day ran to its analysis (its tau and optimum exist)."""
    return day is not None and "failed" not in day


def _tau_for(day: dict[str, Any] | None) -> float | None:
    """The tau a subject's optimization uses: its SSCM day's fit clipped to `PLAUSIBLE_TAU_S`;
    the literature's where the day failed, as a lab without a fit would (the subject's own tau is
    a truth no lab has); None without an SSCM day, which leaves it to the backend (a
    simulation's subject's own: the optimizer's regression apart from the fit's noise)."""
    if day is None:
        return None
    if not _fitted(day):
        return LITERATURE_TAU_S
    return float(np.clip(day["tau_s"], *PLAUSIBLE_TAU_S))


def run_study(spec: StudySpec, progress: Progress | None = None) -> dict[str, Any]:
    """Run the study, write ``study.json`` in its folder, and return that object."""
    out_dir = records.prepare_dir(
        spec.out_dir
        or records.default_dir(f"study-{spec.backend}-n{spec.subjects}-seed{spec.seed}")
    )
    try:
        return _run_study(spec, out_dir, progress)
    except ConfigError:
        # A backend option refused by the first run: nothing measured, so the corrected command
        # may use the same folder.
        records.discard_unmeasured(out_dir)
        raise


def _run_study(spec: StudySpec, out_dir: Path, progress: Progress | None) -> dict[str, Any]:
    workers = spec.workers or os.cpu_count() or 1

    def spread(task: Task, specs: list[RunSpec], label: str) -> list[dict[str, Any]]:
        if progress:
            progress.start(label, len(specs), "runs")

        def report(n: int) -> None:
            if progress:
                progress.update(n)

        if spec.executor == "ray":
            return _map_ray(task, specs, spec.workers, report)
        return _map(task, specs, min(workers, len(specs)), report)

    days: list[dict[str, Any] | None] = [None] * spec.subjects
    if spec.sscm:
        day_specs = [
            RunSpec(
                backend=spec.backend,
                subject=subject,
                seed=spec.seed,
                out_dir=out_dir / "sscm" / f"subject-{subject:04d}",
                backend_options=spec.backend_options,
            )
            for subject in range(spec.subjects)
        ]
        days = list(spread(_sscm_quietly, day_specs, "study SSCM days"))
    results: dict[str, Any] = {}
    per_run: list[dict[str, Any]] = []
    for name in spec.optimizers:
        specs = [
            RunSpec(
                backend=spec.backend,
                subject=subject,
                optimizer=name,
                minutes=spec.minutes,
                seed=spec.seed,
                tau_s=_tau_for(day),
                out_dir=out_dir / "runs" / name / f"subject-{subject:04d}",
                optimizer_options=spec.optimizer_options,
                backend_options=spec.backend_options,
                parameters=spec.parameters,
            )
            for subject, day in enumerate(days)
        ]
        wall0 = time.perf_counter()
        runs = spread(_run_quietly, specs, f"study {name}")
        for row, day in zip(runs, days, strict=True):
            if _fitted(day) and "failed" not in row:
                row["tau_sscm_s"] = day["tau_s"]
                if spec.parameters == PARAMETERS:
                    row["p_optimum_sscm_day"] = day["p_optimum"]
                    row["p_error_sscm"] = abs(row["p_final"] - day["p_optimum"])
        results[name] = {**aggregate(runs), "wall_s": time.perf_counter() - wall0}
        per_run.extend(runs)
    study = {
        "subjects": spec.subjects,
        "backend": spec.backend,
        "minutes": spec.minutes,
        "seed": spec.seed,
        "optimizers": list(spec.optimizers),
        "parameters": list(spec.parameters),
        "optimizer_options": dict(spec.optimizer_options),
        "backend_options": dict(spec.backend_options),
        "sscm": spec.sscm,
        "sscm_days": [d for d in days if d is not None],
        "workers": workers,
        "results": results,
        "per_run": per_run,
        "out_dir": str(out_dir),
    }
    records.write_json(out_dir / "study.json", study)
    return study
