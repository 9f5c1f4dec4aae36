"""The exoskeleton's figures of issue 4: subjects walking with the device unpowered and powered.

Per subject: a walk with the device worn unpowered (the unassisted reference), one without a
device, and one powered at onset `--p` (each after the 20 s unpowered warm-up of `sim.walk`).
It reports the device's peak torque against the unassisted peak biological ankle moment, the
person's own peak moment unassisted and assisted, the valve's opening phase against p, the
largest muscle tension seen at 150 kPa, and falls. Then the loop's speed with and without the
device, measured in this process in alternating blocks. Writes `results.jsonl` next to this file
and prints Markdown tables. Usage:

    python experiments/exo_walk/run.py [--subjects 0 1 ... 7] [--p 0.3] [--minutes 1] [--out FILE]

The hour-long walks at every onset of the issue's grid are `../walk_benchmark/run.py --onsets`.

Peaks are means over strides of each stride's peak. The walker's force plates see a brief toe
bounce after each push-off (the foot lifts for about 50 ms and lands on its toe again, see
`experiments/walk_benchmark/README.md`), which they count as an extra stride with almost no
stance; "stance strides" are those with toe off after half the stride, i.e. the real stances,
and both figures are given.
"""

import argparse
import json
import statistics
import time
from pathlib import Path

from sim.exo import ExoConfig
from sim.gait import Stride
from sim.subjects import subject
from sim.walker import Walker

HERE = Path(__file__).resolve().parent
WARMUP_S = 20.0


def _peaks(strides: list[Stride], mass: float) -> dict[str, float | None]:
    stance = [s for s in strides if s.toe_off_fraction is not None and s.toe_off_fraction > 0.5]

    def mean(values: list[float]) -> float | None:
        return statistics.fmean(values) / mass if values else None

    return {
        "own_all": mean([s.peak_ankle_moment_nm for s in strides]),
        "own_stance": mean([s.peak_ankle_moment_nm for s in stance]),
        "exo_all": mean([s.peak_exo_torque_nm for s in strides]),
        "exo_stance": mean([s.peak_exo_torque_nm for s in stance]),
        "strides": len(strides),
        "stance_strides": len(stance),
    }


def one_walk(number: int, mode: str, p: float | None, minutes: float) -> dict:
    """Walk `number` for the warm-up then `minutes` in `mode` ("none", "unpowered", "powered")."""
    person = subject(number)
    mass = person.body.mass_kg
    walker = Walker(person, exo=None if mode == "none" else ExoConfig())
    walker.step(round(WARMUP_S / walker.tick_s))
    if mode == "powered":
        walker.set_device("powered", p)
    start = walker.time
    end = start + 60.0 * minutes
    device = walker.device
    was_on = [False, False]
    onset_errors: list[float] = []
    tick = walker.tick_s
    max_off_tension = 0.0
    while walker.time < end - 1e-9 and not walker.fell:
        walker.step()
        if device is None:
            continue
        tension = max(device.tension())
        if max(line.pressure for line in device.lines) <= device.config.valve.off_pa + 1.0:
            max_off_tension = max(max_off_tension, tension)
        for i, side in enumerate(("r", "l")):
            on = device.valves_on[i]
            if on and not was_on[i] and p is not None:
                # In units of one control tick's phase advance: 0 <= error < 1 is "within a tick".
                # The tick before must have been below p: the stance under way when the device
                # is switched on opens its valve at once, wherever S is.
                stride = device.controller.stride_estimate(side)
                phase = device.controller.phase(side, walker.time - tick)
                before = device.controller.phase(side, walker.time - 2 * tick)
                if stride is not None and phase is not None and before is not None and before < p:
                    onset_errors.append((phase - p) / (tick / stride))
            was_on[i] = on
    peaks = _peaks(walker.gait.window(start), mass)
    return {
        "subject": number,
        "mode": mode,
        "p": p,
        "fell": walker.fell,
        "fell_at_s": walker.time if walker.fell else None,
        "powered_s": walker.time - start,
        "max_tension_at_150kpa_n": max_off_tension if device is not None else None,
        "onset_error_ticks_min": min(onset_errors) if onset_errors else None,
        "onset_error_ticks_max": max(onset_errors) if onset_errors else None,
        "onsets": len(onset_errors),
        "muscle_radius_mm": 1e3 * device.muscle.radius_m if device is not None else None,
        **peaks,
    }


def speed(number: int, blocks: int = 200, ticks: int = 50) -> dict:
    """Steps per second of the walking loop without and with the powered device, alternating
    short blocks (the machine is shared: the median block is the figure)."""
    person = subject(number)
    walkers = {"none": Walker(person), "powered": Walker(person, exo=ExoConfig())}
    walkers["powered"].set_device("powered", 0.3)
    for walker in walkers.values():
        walker.step(2500)
    times: dict[str, list[float]] = {name: [] for name in walkers}
    for _ in range(blocks):
        for name, walker in walkers.items():
            begin = time.perf_counter()
            walker.step(ticks)
            times[name].append(time.perf_counter() - begin)
    steps = ticks * walkers["none"].config.ticks
    rate = {name: steps / statistics.median(t) for name, t in times.items()}
    return {
        "steps_per_s_without": rate["none"],
        "steps_per_s_with": rate["powered"],
        "wall_time_ratio": rate["none"] / rate["powered"],
        "fell": [walker.fell for walker in walkers.values()],
    }


def _fmt(value: float | None, digits: int = 2) -> str:
    return "n/a" if value is None else f"{value:.{digits}f}"


def table(rows: list[dict]) -> str:
    by = {(r["subject"], r["mode"]): r for r in rows}
    lines = [
        "| subject | device N m/kg (stance / all strides) | % of unassisted peak (stance / all) "
        "| own peak unassisted N m/kg (stance / all) | own peak assisted (stance / all) "
        "| own drop % (stance) | no-device own peak (stance) | valve onset - p, ticks "
        "| max tension at 150 kPa N | fell |",
        "|" + " --- |" * 10,
    ]
    for number in sorted({r["subject"] for r in rows}):
        un, on, bare = by[(number, "unpowered")], by[(number, "powered")], by[(number, "none")]
        pct_stance = 100 * on["exo_stance"] / un["own_stance"]
        pct_all = 100 * on["exo_all"] / un["own_all"]
        drop = 100 * (1 - on["own_stance"] / un["own_stance"])
        fell = f"yes, at {on['fell_at_s']:.1f} s" if on["fell"] else "no"
        if un["fell"]:
            fell += f" (unpowered fell at {un['fell_at_s']:.1f} s)"
        lines.append(
            f"| {number} | {_fmt(on['exo_stance'])} / {_fmt(on['exo_all'])} "
            f"| {pct_stance:.0f} / {pct_all:.0f} "
            f"| {_fmt(un['own_stance'])} / {_fmt(un['own_all'])} "
            f"| {_fmt(on['own_stance'])} / {_fmt(on['own_all'])} | {drop:.1f} "
            f"| {_fmt(bare['own_stance'])} "
            f"| {_fmt(on['onset_error_ticks_min'])} to {_fmt(on['onset_error_ticks_max'])} "
            f"({on['onsets']}) | {_fmt(max(un['max_tension_at_150kpa_n'], 0.0), 3)} | {fell} |"
        )
    return "\n".join(lines)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--subjects", type=int, nargs="+", default=list(range(8)))
    parser.add_argument("--p", type=float, default=0.3)
    parser.add_argument("--minutes", type=float, default=1.0)
    parser.add_argument("--out", type=Path, default=HERE / "results.jsonl")
    args = parser.parse_args()
    rows = []
    with args.out.open("w") as out:
        for number in args.subjects:
            for mode, p in (("unpowered", None), ("none", None), ("powered", args.p)):
                row = one_walk(number, mode, p, args.minutes)
                rows.append(row)
                out.write(json.dumps(row) + "\n")
                out.flush()
        timing = speed(0)
        out.write(json.dumps({"speed": timing}) + "\n")
    print(table(rows))
    print()
    print(
        f"loop without device {timing['steps_per_s_without']:.0f} steps/s, with the powered "
        f"device {timing['steps_per_s_with']:.0f} steps/s: "
        f"wall time x{timing['wall_time_ratio']:.3f}"
    )


if __name__ == "__main__":
    main()
