"""Figures of a run, an SSCM day or a study, drawn from their folders alone (PNG, matplotlib).

After the seed's figures: Fig. 5 (SSCM condition means, their cubic and the unpowered line), Fig. 6
(raw breaths, the instantaneous cost and the model's estimate over the protocol) and Fig. 7 (the
optimizer's gradient fits laid on the ground truth, with w_1, start and final setting); and for a
study the error in p over time of each optimizer, across subjects. A run over two parameters has,
instead of Fig. 7, its path of settings on the ground truth's contours (``path.png``), and a study
over several its distance to the optimum.
"""

from pathlib import Path
from typing import Any

import numpy as np

from bilo import records, sscm
from bilo.backend import net_from_json
from bilo.errors import ConfigError
from bilo.metrics import settings_of
from bilo.optimizers.koller import window_estimate
from bilo.sensor import FloatArray, propagate

PASS_COLOUR = "tab:green"
FAIL_COLOUR = "tab:red"


def _pyplot() -> Any:
    import matplotlib

    matplotlib.use("Agg")  # files only: no display needed
    import matplotlib.pyplot as plt

    return plt


def _load(path: Path) -> Any:
    return records.read_json(path) if path.exists() else None


def _save(plt: Any, fig: Any, path: Path) -> Path:
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def kind_of(folder: Path) -> str:
    """``run``, ``sscm`` or ``study``, from the files in `folder`."""
    if (folder / "study.json").exists():
        return "study"
    summary = _load(folder / records.SUMMARY) or {}
    if summary.get("kind") == "sscm":
        return "sscm"
    if (folder / records.BREATHS).exists() and (folder / records.CONFIG).exists():
        return "run"
    raise ConfigError(f"{str(folder)!r} holds no run, SSCM day or study records")


def plot(folder: Path) -> list[Path]:
    """Write the figures of the records in `folder` next to them; returns their paths."""
    kind = kind_of(folder)
    if kind == "study":
        return [plot_study(folder)]
    if kind == "sscm":
        return plot_sscm(folder)
    return plot_run(folder)


def _column(rows: list[dict[str, Any]], key: str) -> FloatArray:
    return np.array([np.nan if r.get(key) is None else r[key] for r in rows], dtype=float)


def plot_run(folder: Path) -> list[Path]:
    """`breaths.png` (Fig. 6-like) and `fits.png` (Fig. 7-like) of an optimization run."""
    plt = _pyplot()
    rows = list(records.read_records(folder / records.BREATHS))
    if not rows:
        raise ConfigError(f"{str(folder)!r} has no breaths recorded yet")
    summary = _load(folder / records.SUMMARY) or {}
    truth = _load(folder / records.TRUTH)
    tau = summary.get("tau_s") or 42.0
    parameters = summary.get("parameters") or ["onset"]
    t_min = _column(rows, "t_s") / 60.0
    y, p_i, p_k = _column(rows, "y"), settings_of(rows, "p_i"), settings_of(rows, "p_k")

    fig, (top, bottom) = plt.subplots(2, 1, figsize=(10, 7), sharex=True, height_ratios=[3, 2])
    top.plot(t_min, y, ".", ms=3, color="tab:blue", alpha=0.6, label="measured breaths $\\hat y_i$")
    if truth is not None:
        one = p_i[:, 0] if len(parameters) == 1 else p_i
        gross = truth["standing_w_per_kg"] + net_from_json(truth, one)
        top.step(
            t_min,
            gross,
            where="pre",
            color="tab:olive",
            lw=1.2,
            label="instantaneous cost $x(p_i)$ (truth)",
        )
    for n, (start, stop, row) in enumerate(_windows(rows)):
        y_bar = window_estimate(rows[start:stop], row, tau, parameters)
        top.plot(
            t_min[start:stop],
            y_bar,
            color="tab:orange",
            lw=1.5,
            label="model estimate $\\bar y_i$" if n == 0 else None,
        )
    top.set_ylabel("metabolic power (W/kg, gross)")
    top.legend(loc="upper right", fontsize=8)
    top.set_title(
        f"{summary.get('optimizer', 'run')} on {summary.get('backend', '?')}, "
        f"subject {summary.get('subject', '?')}"
    )
    optimum = summary.get("setting_optimum") or {}
    for j, name in enumerate(parameters):
        # The seed's names for the onset; the others by their own.
        label = "p" if name == "onset" else name
        bottom.plot(
            t_min, p_i[:, j], color=f"C{7 + j}", lw=0.8, alpha=0.7, label=f"applied {label}$_i$"
        )
        bottom.plot(t_min, p_k[:, j], color=f"C{4 + j}", lw=2, label=f"current {label}$_k$")
        if optimum.get(name) is not None:
            bottom.axhline(optimum[name], color=f"C{4 + j}", ls="--", lw=1, label=f"true {label}*")
    for row in rows:
        if row.get("evaluated"):
            colour = PASS_COLOUR if row.get("passed") else FAIL_COLOUR
            bottom.axvline(row["t_s"] / 60.0, color=colour, lw=0.6, alpha=0.6)
    bottom.set_xlabel("time (min)")
    bottom.set_ylabel(
        "onset p (fraction of stride)" if len(parameters) == 1 else "setting (fraction of stride)"
    )
    bottom.legend(loc="upper right", fontsize=8, ncol=len(parameters))
    breaths_png = _save(plt, fig, folder / "breaths.png")
    if len(parameters) == 2:
        return [breaths_png, _plot_path(folder, p_i, p_k, summary, truth)]
    if len(parameters) > 2:
        return [breaths_png]
    return [breaths_png, _plot_fits(folder, rows, summary, truth)]


def _plot_path(
    folder: Path, p_i: FloatArray, p_k: FloatArray, summary: dict[str, Any], truth: Any
) -> Path:
    """`path.png`: the settings of a two-parameter run on the ground truth's contours."""
    plt = _pyplot()
    names = summary["parameters"]
    fig, ax = plt.subplots(figsize=(8, 6))
    if truth is not None and "axes" in truth:
        x, y = (np.asarray(a) for a in truth["axes"])
        levels = ax.contourf(x, y, np.asarray(truth["net_w_per_kg"]).T, levels=20, cmap="viridis")
        fig.colorbar(levels, ax=ax, label="ground truth, net metabolic power (W/kg)")
    ax.plot(p_i[:, 0], p_i[:, 1], ".", ms=3, color="w", alpha=0.5, label="applied settings")
    ax.plot(p_k[:, 0], p_k[:, 1], "-", lw=2, color="tab:red", label="recommendation $p_k$")
    ax.plot(*p_k[0], "o", ms=10, color="tab:red", label="start")
    ax.plot(*p_k[-1], "*", ms=16, color="tab:red", label="final")
    optimum = summary.get("setting_optimum")
    if optimum is not None:
        ax.plot(optimum[names[0]], optimum[names[1]], "X", ms=12, color="k", label="true optimum")
    ax.set_xlabel(f"{names[0]} (fraction of stride)")
    ax.set_ylabel(f"{names[1]} (fraction of stride)")
    ax.set_title("settings on the ground truth")
    ax.legend(fontsize=8, loc="upper right")
    return _save(plt, fig, folder / "path.png")


def _windows(rows: list[dict[str, Any]]) -> list[tuple[int, int, dict[str, Any]]]:
    """(first, end, evaluation row) of each evaluation window of the records."""
    out = []
    for k, row in enumerate(rows):
        if row.get("evaluated") and row.get("lambda_0") is not None:
            out.append((k + 1 - int(row["window_breaths"]), k + 1, row))
    return out


def _plot_fits(
    folder: Path, rows: list[dict[str, Any]], summary: dict[str, Any], truth: Any
) -> Path:
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(8, 5.5))
    standing = 0.0
    if truth is not None:
        standing = truth["standing_w_per_kg"]
        ax.plot(truth["p"], truth["net_w_per_kg"], color="k", lw=2, label="ground truth (net)")
        ax.axvline(truth["p_optimum"], color="k", ls=":", lw=1)
    for start, stop, row in _windows(rows):
        window = rows[start:stop]
        p = _column(window, "p_i")
        grid = np.linspace(p.min(), p.max(), 10)
        colour = PASS_COLOUR if row["passed"] else FAIL_COLOUR
        ax.plot(grid, row["lambda_0"] + row["lambda_1"] * grid - standing, color=colour, lw=2)
        centre = float(np.median(p))
        ax.annotate(
            f"$w_1$={row['w_1']:.2f}",
            (centre, row["lambda_0"] + row["lambda_1"] * centre - standing),
            textcoords="offset points",
            xytext=(0, 8),
            ha="center",
            fontsize=8,
            color=colour,
        )
    start_p, end_p = summary.get("p_start"), summary.get("p_final")
    if truth is not None and start_p is not None and end_p is not None:
        for p, marker, label in ((start_p, "o", "start"), (end_p, "*", "final")):
            ax.plot(
                p,
                np.interp(p, truth["p"], truth["net_w_per_kg"]),
                marker,
                ms=12,
                color="tab:blue",
                label=f"{label} p = {p:.3f}",
            )
    ax.plot([], [], color=PASS_COLOUR, lw=2, label="gradient fit, confident (step)")
    ax.plot([], [], color=FAIL_COLOUR, lw=2, label="gradient fit, not confident")
    ax.set_xlabel("onset p (fraction of stride)")
    ax.set_ylabel("metabolic power (W/kg, net)" if truth is not None else "W/kg, gross")
    ax.set_title("gradient fits on the ground truth")
    ax.legend(fontsize=8)
    path = _save(plt, fig, folder / "fits.png")
    return path


def plot_sscm(folder: Path) -> list[Path]:
    """`sscm_costs.png` (Fig. 5-like) and `sscm_breaths.png` (Fig. 6-like) of an SSCM day."""
    plt = _pyplot()
    summary = _load(folder / records.SUMMARY)
    config = _load(folder / records.CONFIG)
    truth = _load(folder / records.TRUTH)
    rows = list(records.read_records(folder / records.BREATHS))
    settings, x_bar = summary["settings"], summary["x_bar"]

    fig, ax = plt.subplots(figsize=(8, 5.5))
    grid = np.linspace(0.13, 0.58, 200)
    ax.plot(grid, np.polyval(summary["poly"], grid), color="gold", lw=2.5, label="cubic fit")
    for n, (p, x) in enumerate(zip(settings, x_bar, strict=True), start=1):
        ax.plot(p, x, "o", color=f"C{n % 10}", ms=9)
        ax.annotate(str(n), (p, x), textcoords="offset points", xytext=(6, 4), fontsize=9)
    ax.axhline(summary["unpowered_w_per_kg"], color="k", ls="--", lw=1, label="unpowered")
    ax.axvline(
        summary["p_optimum"],
        color="gold",
        ls=":",
        lw=1.5,
        label=f"SSCM optimum p = {summary['p_optimum']:.3f}",
    )
    if truth is not None:
        ax.plot(truth["p"], truth["net_w_per_kg"], color="gray", lw=1, label="ground truth")
    ax.set_xlabel("onset p (fraction of stride)")
    ax.set_ylabel("metabolic power (W/kg, net: standing subtracted)")
    ax.set_title(
        f"steady-state cost mapping, subject {summary['subject']} (numbers: order of conditions)"
    )
    ax.legend(fontsize=8)
    costs_png = _save(plt, fig, folder / "sscm_costs.png")

    data = sscm.data_from_records(rows)
    t_min, y, h, condition = data.t_s / 60.0, data.y, data.h_s, data.condition
    means = sscm.condition_means(data)
    fig, ax = plt.subplots(figsize=(11, 5))
    ax.plot(t_min, y, ".", ms=3, color="tab:blue", alpha=0.5, label="measured breaths $\\hat y_i$")
    ax.step(
        t_min,
        means[condition],
        where="pre",
        color="tab:olive",
        lw=1.5,
        label="condition means $\\bar x(p_i)$ (last 3 min)",
    )
    first = summary["tau_first_breath"]
    y_bar = propagate(means[condition][first:], h[first:], summary["tau_s"], summary["y_bar_1"])
    ax.plot(
        t_min[first:],
        y_bar,
        color="tab:orange",
        lw=1.5,
        label=f"model estimate $\\bar y_i$ (tau = {summary['tau_s']:.1f} s)",
    )
    labels = ["S", "UP"] + [f"P{k}" for k in range(1, len(config["protocol"]) - 1)]
    for c, label in enumerate(labels):
        inside = t_min[condition == c]
        if inside.size:
            ax.axvline(inside[0], color="gray", lw=0.5)
            ax.text(inside.mean(), ax.get_ylim()[1], label, ha="center", va="bottom", fontsize=8)
    ax.set_xlabel("time (min)")
    ax.set_ylabel("metabolic power (W/kg, gross)")
    ax.legend(fontsize=8, loc="lower right")
    breaths_png = _save(plt, fig, folder / "sscm_breaths.png")
    return [costs_png, breaths_png]


def plot_study(folder: Path) -> Path:
    """`study_error.png`: |p_k - p_optimum| over time per optimizer (median and quartiles);
    with several parameters the distance of the setting p_k to the optimum."""
    plt = _pyplot()
    study = _load(folder / "study.json")
    several = len(study.get("parameters", ["onset"])) > 1
    grid = np.arange(0.0, study["minutes"] + 1e-9, 0.5)
    fig, ax = plt.subplots(figsize=(8, 5))
    for n, name in enumerate(study["optimizers"]):
        curves = []
        for run in (r for r in study["per_run"] if r["optimizer"] == name):
            rows = list(records.read_records(Path(run["out_dir"]) / records.BREATHS))
            if not rows or run.get("setting_optimum") is None:
                continue
            t = _column(rows, "t_s") / 60.0
            start = np.array(list(run["setting_start"].values()), dtype=float)
            p_k = np.vstack([start, settings_of(rows, "p_k")])
            optimum = np.array(list(run["setting_optimum"].values()), dtype=float)
            index = np.searchsorted(t, grid, side="right")
            curves.append(np.linalg.norm(p_k[index] - optimum, axis=1))
        if not curves:
            continue
        q25, q50, q75 = np.percentile(np.array(curves), [25, 50, 75], axis=0)
        ax.plot(grid, q50, color=f"C{n}", lw=2, label=f"{name}: median over {len(curves)}")
        ax.fill_between(grid, q25, q75, color=f"C{n}", alpha=0.2, label=f"{name}: quartiles")
    ax.set_xlabel("time (min)")
    ax.set_ylabel(
        "distance of p_k to the optimum (fraction of stride)"
        if several
        else "|p_k - p_optimum| (fraction of stride)"
    )
    ax.set_title(f"study: {study['subjects']} subjects on {study['backend']}")
    ax.legend(fontsize=8)
    path = _save(plt, fig, folder / "study_error.png")
    return path
