"""CMA-ES search of the reflex person's gains (`sim/reflex.py`, route (b) of issue 3).

A candidate is a vector of log-factors on the start's gains (additive, in 10-degree units, on the
angles; the trunk's reference lean is held in 0-15 degrees). Each candidate walks the `--walks`
in turn from the standard start, 10 s each by default: a plain number is the subject walking
without a device, `N:P` subject N wearing the exoskeleton, powered at onset P from a third of
the walk on. The cost:

* a fall (or the trunk pitching out of -11..34 degrees, or the hip sinking by 15% of the leg)
  costs more than any walk that does not fall: 10000, less 100 per second walked and 20 per
  alternating step, both counted only for ground gained forward; the walks after it are not
  walked and count as falls at the start;
* an unassisted walk that does not fall: squared distance from 1.2 m/s (100 per 0.05 m/s
  squared), squared distances outside narrowed ranges of toe off, peak ankle moment, stride time
  and peak ankle power, of the stance's peak dorsiflexion (people: about 10 degrees, Winter
  1991; it is where the exoskeleton, sized for a dorsiflexed ankle, can pull) and of the swing's
  (people: about 0-5 degrees; a swing ankle far more dorsiflexed leaves no room for the device's
  strap to be taut in late stance yet slack in swing) and of the ankle's share of the late
  stance's positive joint work (people: the largest share), each weighted per range width
  squared (`RANGES`: 1000, 100 for toe off, 0 for the swing and the ankle's share); 40 x the net
  metabolic power (the fibres' work, W/kg) and 5 x the muscles' maintenance heat (W/kg, an
  effort measure). `--weight NAME=W` sets any of these weights (`metabolic` for the metabolic
  power's);
* an assisted walk that does not fall costs nothing more.

    python experiments/reflex_search/search.py --start experiments/reflex_search/stage1.json \\
        --walks 0 7 0:0.25 6:0.5 --sigma 0.15 --seed 9 --out best.json

Without `--start` the search begins at Geyer and Herr's (2010) published gains (`GEYER_HERR`).
CMA-ES draws from its own seeded generator and the walks are deterministic, so a run is
reproducible for its arguments; the best candidate so far is written to `--out` and one line per
generation (evaluations, best of the generation, best so far) to `--out` with `.log`.
"""

import argparse
import itertools
import json
import math
import multiprocessing
from dataclasses import asdict, fields
from pathlib import Path
from typing import Any

import cma
import numpy as np

from sim.gait import summarize
from sim.reflex import ReflexGains, ReflexPerson
from sim.subjects import subject
from sim.walker import Walker, WalkerConfig

NAMES = [f.name for f in fields(ReflexGains)]
# Geyer and Herr 2010, Table II (stance and swing reflexes), as this model names them.
GEYER_HERR = ReflexGains(
    pre_sol=0.01,
    pre_ta=0.01,
    pre_gas=0.01,
    pre_vas=0.09,
    pre_ham=0.05,
    pre_glu=0.05,
    pre_hfl=0.05,
    g_sol=1.2,
    g_sol_ta=0.3,
    g_ta=1.1,
    ta_loff=0.71,
    g_gas=1.1,
    g_vas=1.15,
    knee_k=2.0,
    knee_off_deg=10.0,
    k_bw=1.0,
    delta_s=0.25,
    trunk_kp=1.91,
    trunk_kd=0.2,
    trunk_ref_deg=6.0,
    g_hfl=0.35,
    hfl_loff=0.60,
    g_ham_hfl=4.0,
    ham_loff=0.85,
    k_lean=1.15,
    g_ham=0.65,
    g_glu=0.4,
)
Walk = tuple[int, float | None]


def decode(x: np.ndarray, start: ReflexGains) -> ReflexGains:
    values = {}
    for name, xi in zip(NAMES, x, strict=True):
        base = getattr(start, name)
        if name == "trunk_ref_deg":
            values[name] = float(np.clip(base + 5.0 * xi, 0.0, 15.0))
        elif name.endswith("_deg"):
            values[name] = float(np.clip(base + 10.0 * xi, -40.0, 40.0))
        else:
            values[name] = float(np.clip(base * math.exp(xi), 0.0, 19.0))
    return ReflexGains(**values)


def walk(gains: ReflexGains, number: int, seconds: float, onset: float | None) -> dict[str, Any]:
    """One walk's figures over its second half (see the module docstring)."""
    s = subject(number)
    config = WalkerConfig(person="reflex")
    w = Walker(s, config, gains=gains, exo=None if onset is None else config.fitted_exo())
    person = w.person
    assert isinstance(person, ReflexPerson)
    upright = True
    heat0 = t0 = None
    # The right ankle's largest dorsiflexion in each stance of the scored half, from 0.15 s after
    # heel strike (the landing's dorsiflexed foot is not midstance), and in each swing, deg.
    peaks: list[float] = []
    swing_peaks: list[float] = []
    was_stance = False
    landed = 0.0
    while w.time < seconds and not w.fell:
        w.step(5)
        if heat0 is not None:
            stance = bool(person.stance["r"])
            angle = math.degrees(float(w.data.qpos[5]))
            if stance and not was_stance:
                peaks.append(-90.0)
                landed = w.time
            elif stance and peaks and w.time - landed > 0.15:
                peaks[-1] = max(peaks[-1], angle)
            elif not stance and was_stance:
                swing_peaks.append(angle)
            elif not stance and swing_peaks:
                swing_peaks[-1] = max(swing_peaks[-1], angle)
            was_stance = stance
        powered = w.device is not None and w.device.mode == "powered"
        if onset is not None and not powered and w.time >= seconds / 3:
            w.set_device("powered", onset)
        if heat0 is None and w.time >= seconds / 2:
            heat0, t0 = person.heat_j, w.time
            w.metabolics.reset_totals()
        if not -0.2 < w.data.qpos[2] < 0.6 or w.data.qpos[1] < -0.15 * s.body.leg_length:
            upright = False
            break
    x = float(w.data.qpos[0])
    sides = [e.side for e in w.events if e.kind == "heel_strike"]
    steps = sum(1 for a, b in itertools.pairwise(sides) if a != b)
    out: dict[str, Any] = {"fell": w.fell or not upright, "t": w.time, "x": x, "steps": steps}
    if not out["fell"] and heat0 is not None and t0 is not None:
        g = summarize(w.gait.window(seconds / 2), s.body.mass_kg)
        out.update(
            speed=x / w.time,
            stride=g.stride_time_s,
            toe_off=g.toe_off_fraction,
            moment=g.peak_ankle_moment_nm_per_kg,
            power=g.peak_ankle_power_w_per_kg,
            raw_net=w.metabolics.raw_net_w_per_kg(),
            net=w.metabolics.net_w_per_kg(),
            heat=(person.heat_j - heat0) / (w.time - t0) / s.body.mass_kg,
            dorsiflexion=float(np.mean(peaks[1:-1])) if len(peaks) > 2 else math.nan,
            swing_dorsiflexion=(
                float(np.mean(swing_peaks[1:-1])) if len(swing_peaks) > 2 else math.nan
            ),
            ankle_share=g.late_stance_work_share_ankle,
        )
    return out


# (figure, narrowed range, weight): toe off is weighted down because the feet's geometry, not
# the gains, appears to hold it near 0.555 (README.md).
RANGES = (
    ("toe_off", 0.60, 0.66, 100.0),
    ("moment", 1.3, 1.7, 1000.0),
    ("stride", 1.0, 1.2, 1000.0),
    ("power", 2.5, 4.0, 1000.0),
    ("dorsiflexion", 8.0, 14.0, 1000.0),
    ("swing_dorsiflexion", -5.0, 8.0, 0.0),
    ("ankle_share", 0.5, 0.8, 0.0),
)


def cost(job: tuple[np.ndarray, ReflexGains, list[Walk], float, dict[str, float]]) -> float:
    x, start, walks, seconds, weights = job
    gains = decode(np.asarray(x), start)
    total = 0.0
    for k, (number, onset) in enumerate(walks):
        r = walk(gains, number, seconds, onset)
        if r["fell"]:
            ahead = max(r["x"], 0.0)
            total += 10000.0 - 100.0 * min(r["t"], ahead) - 20 * min(r["steps"], 2 * ahead)
            return total + 10000.0 * (len(walks) - k - 1)
        if onset is not None:
            continue
        total += min(100.0 * (r["speed"] - 1.2) ** 2 / 0.05**2, 3000.0)
        for key, lo, hi, _ in RANGES:
            v = r[key]
            out = 1.0 if v != v else max(lo - v, 0.0, v - hi) / (hi - lo)
            total += weights[key] * out**2
        total += min(weights["metabolic"] * r["net"] + 5.0 * r["heat"], 5000.0)
    return total


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--sigma", type=float, default=0.3)
    ap.add_argument("--evaluations", type=int, default=2000)
    ap.add_argument("--seconds", type=float, default=10.0)
    ap.add_argument(
        "--walks",
        nargs="+",
        default=["0", "7", "0:0.25", "6:0.5"],
        help="subject, or subject:onset for a powered walk wearing the exoskeleton",
    )
    ap.add_argument(
        "--weight",
        action="append",
        default=[],
        metavar="NAME=VALUE",
        help="a cost weight other than its default: metabolic (per W/kg net, 40) or a range's "
        f"({', '.join(f'{k} {w:g}' for k, _, _, w in RANGES)}); repeatable",
    )
    ap.add_argument("--start", type=Path, help="JSON of ReflexGains to start from")
    ap.add_argument("--out", type=Path, default=Path("experiments/reflex_search/best.json"))
    ap.add_argument("--workers", type=int, default=2)
    a = ap.parse_args()
    start = ReflexGains(**json.loads(a.start.read_text())) if a.start else GEYER_HERR
    walks: list[Walk] = [
        (int(w.split(":")[0]), float(w.split(":")[1]) if ":" in w else None) for w in a.walks
    ]
    weights = {"metabolic": 40.0} | {k: w for k, _, _, w in RANGES}
    for item in a.weight:
        name, _, value = item.partition("=")
        if name not in weights:
            ap.error(f"--weight: no cost term {name!r} (known: {', '.join(weights)})")
        weights[name] = float(value)
    options = {"seed": a.seed, "maxfevals": a.evaluations, "verbose": -9}
    es = cma.CMAEvolutionStrategy(np.zeros(len(NAMES)), a.sigma, options)
    best = math.inf
    with a.out.with_suffix(".log").open("w") as log, multiprocessing.Pool(a.workers) as pool:
        while not es.stop():
            xs = es.ask()
            fs = pool.map(cost, [(x, start, walks, a.seconds, weights) for x in xs])
            es.tell(xs, fs)
            i = int(np.argmin(fs))
            if fs[i] < best:
                best = fs[i]
                a.out.write_text(json.dumps(asdict(decode(xs[i], start)), indent=1) + "\n")
            print(es.countevals, round(min(fs), 2), round(best, 2), file=log, flush=True)


if __name__ == "__main__":
    main()
