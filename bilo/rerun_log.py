"""Rerun recordings of runs and SSCM days, on one timeline of session time (``session_time``).

Entities of an optimization run:
    ``breaths/measured``        each breath's measurement y_i (W/kg)
    ``breaths/model_estimate``  each evaluation window's fitted model y_bar_i (eqs. 4-8)
    ``cost/instantaneous``      the true instantaneous cost x(p_i), when the backend knows it
    ``setting/p_i``, ``setting/p_k``, ``setting/p_optimum``  the onset's
    ``setting/<name>_i``, ``_k``, ``_optimum``  each further parameter's (e.g. ``end``)
    ``fits/w_1``, ``fits/lambda_1``  each evaluation's Akaike weight and gradient
                                (``fits/lambda_1_<name>`` per parameter with several)
    ``events``                  a text line per evaluation (passed or failed) and per step
Entities of an SSCM day: ``breaths/measured``, ``sscm/condition_mean`` (each breath's condition
mean), ``events`` (the condition schedule), and static ``sscm/landscape/*`` (the condition means,
their cubic and, when known, the true landscape, in (p, W/kg) coordinates).

Breath data are sent in batches with `send_columns`, which keeps the recording's cost small.
"""

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from bilo import sscm
from bilo.backend import net_from_json
from bilo.errors import ConfigError
from bilo.optimizers.koller import window_estimate

TIMELINE = "session_time"
_BATCH = 64


def open_stream(path: Path | None, spawn: bool, name: str) -> Any:
    """A recording stream saving to `path` and/or streaming to a spawned viewer."""
    import rerun as rr

    if path is None and not spawn:
        raise ConfigError("a rerun recording needs a file (--rerun FILE.rrd) or --rerun-spawn")
    stream = rr.RecordingStream("bilo", recording_id=name)
    sinks: list[Any] = []
    if path is not None:
        sinks.append(rr.FileSink(str(path)))
    if spawn:
        stream.spawn(connect=False)
        sinks.append(rr.GrpcSink())
    stream.set_sinks(*sinks)
    return stream


class _Columns:
    """Scalars of several entities gathered per breath and sent together."""

    def __init__(self, stream: Any) -> None:
        self.stream = stream
        self._data: dict[str, tuple[list[float], list[float]]] = {}

    def add(self, entity: str, t_s: float, value: float | None) -> None:
        if value is None or not np.isfinite(value):
            return
        times, values = self._data.setdefault(entity, ([], []))
        times.append(t_s)
        values.append(float(value))

    def send(self) -> None:
        import rerun as rr

        for entity, (times, values) in self._data.items():
            if times:
                self.stream.send_columns(
                    entity,
                    indexes=[rr.TimeColumn(TIMELINE, duration=np.asarray(times))],
                    columns=rr.Scalars.columns(scalars=np.asarray(values)),
                )
        self._data.clear()

    def text(self, entity: str, times: Sequence[float], lines: Sequence[str]) -> None:
        import rerun as rr

        if times:
            self.stream.send_columns(
                entity,
                indexes=[rr.TimeColumn(TIMELINE, duration=np.asarray(times))],
                columns=rr.TextLog.columns(text=list(lines)),
            )


def _style(stream: Any) -> None:
    import rerun as rr

    stream.log(
        "breaths/measured", rr.SeriesPoints(names="measured y_i", marker_sizes=2), static=True
    )
    stream.log(
        "breaths/model_estimate", rr.SeriesLines(names="model estimate", widths=2), static=True
    )
    stream.log("setting/p_k", rr.SeriesLines(names="p_k", widths=3), static=True)


class RunRecorder:
    """Observes an optimization loop's records and writes them to a rerun stream.

    Args:
        stream: an open recording stream (`open_stream`).
        tau_s: the optimizer's tau, to redraw each evaluation's model estimate.
        truth: the run's ``truth.json`` content, or None.
        parameters: the run's shaping parameters, in the order of its settings.
    """

    def __init__(
        self,
        stream: Any,
        tau_s: float,
        truth: Mapping[str, Any] | None,
        parameters: Sequence[str] = ("onset",),
    ) -> None:
        self.stream = stream
        self._tau = tau_s
        self._truth = truth
        self._parameters = tuple(parameters)
        # The seed's names for the onset, the parameter's own for the others.
        self._names = ["p" if n == "onset" else n for n in self._parameters]
        self._columns = _Columns(stream)
        self._rows: list[Mapping[str, Any]] = []
        self._events: tuple[list[float], list[str]] = ([], [])
        _style(stream)

    def append(self, record: Mapping[str, Any]) -> None:
        self._rows.append(record)
        t, c = record["t_s"], self._columns
        c.add("breaths/measured", t, record["y"])
        p_i, p_k = np.atleast_1d(record["p_i"]), np.atleast_1d(record["p_k"])
        for j, name in enumerate(self._names):
            c.add(f"setting/{name}_i", t, float(p_i[j]))
            c.add(f"setting/{name}_k", t, float(p_k[j]))
        if self._truth is not None:
            net = float(net_from_json(self._truth, p_i if len(p_i) > 1 else p_i[0])[0])
            c.add("cost/instantaneous", t, self._truth["standing_w_per_kg"] + net)
            optimum = self._truth.get("optimum", [self._truth["p_optimum"]])
            for name, value in zip(self._names, optimum, strict=True):
                c.add(f"setting/{name}_optimum", t, float(value))
        if record.get("evaluated"):
            self._evaluation(record)
        if len(self._rows) % _BATCH == 0:
            self.flush()

    def _evaluation(self, record: Mapping[str, Any]) -> None:
        t, c = record["t_s"], self._columns
        c.add("fits/w_1", t, record.get("w_1"))
        if len(self._parameters) == 1:
            c.add("fits/lambda_1", t, record.get("lambda_1"))
        else:
            for name in self._parameters:
                c.add(f"fits/lambda_1_{name}", t, record.get(f"lambda_1_{name}"))
        verdict = "passed" if record.get("passed") else "failed"
        line = f"evaluation at p_k={_first(record['p_k']):.4f}: w_1={record['w_1']:.3f} {verdict}"
        if record.get("lambda_0") is not None:
            window = self._rows[-int(record["window_breaths"]) :]
            y_bar = window_estimate(window, record, self._tau, self._parameters)
            for row, value in zip(window, y_bar, strict=True):
                c.add("breaths/model_estimate", row["t_s"], float(value))
        if record.get("passed"):
            line += f"; step to p_k={_first(record['p_k']):.4f} (k={record.get('k')})"
        self._events[0].append(t)
        self._events[1].append(line)

    def flush(self) -> None:
        self._columns.send()
        self._columns.text("events", *self._events)
        self._events = ([], [])

    def close(self) -> None:
        self.flush()
        self.stream.flush()
        self.stream.disconnect()


def record_sscm(
    stream: Any,
    rows: Sequence[Mapping[str, Any]],
    analysis: Mapping[str, Any],
    labels: Sequence[str],
    truth: Mapping[str, Any] | None,
) -> None:
    """Write an SSCM day's breaths, schedule, condition means and landscape to `stream`."""
    import rerun as rr

    _style(stream)
    columns = _Columns(stream)
    data = sscm.data_from_records(rows)
    condition, t = data.condition, data.t_s
    means = sscm.condition_means(data)
    for row, mean in zip(rows, means[condition], strict=True):
        columns.add("breaths/measured", row["t_s"], row["y"])
        columns.add("sscm/condition_mean", row["t_s"], float(mean))
    columns.send()
    starts = [float(t[condition == k].min()) for k in range(condition.max() + 1)]
    columns.text("events", starts, [f"condition {k + 1}: {labels[k]}" for k in range(len(starts))])
    p, x = np.asarray(analysis["settings"]), np.asarray(analysis["x_bar"])
    stream.log("sscm/landscape/means", rr.Points2D(np.c_[p, x], radii=0.004), static=True)
    grid = np.linspace(0.13, 0.58, 100)
    cubic = np.c_[grid, np.polyval(analysis["poly"], grid)]
    stream.log("sscm/landscape/cubic", rr.LineStrips2D([cubic]), static=True)
    if truth is not None:
        true = np.c_[truth["p"], truth["net_w_per_kg"]]
        stream.log("sscm/landscape/truth", rr.LineStrips2D([true]), static=True)
    stream.flush()
    stream.disconnect()


def _first(value: float | Sequence[float]) -> float:
    return float(value) if isinstance(value, int | float) else float(value[0])
