"""Force-plate gait events against the simulator's own contact changes (a validation tool).

Used by `tests/simulation/test_walk.py` (one minute) and `experiments/walk_benchmark` (ten minutes).
"""

from dataclasses import dataclass

from sim.body import SIDES
from sim.walker import Walker

# A contact state that lasts less than this is a toe brushing the floor or a heel chattering on
# touch-down: too short for a gait event, and merged into the state around it.
BLIP_S = 0.020
TOLERANCE_S = 0.020


@dataclass(frozen=True)
class EventCheck:
    """Detected against true events after the first second (start-up)."""

    true_events: int
    detected_events: int
    blips: int
    matched: int
    worst_error_s: float

    @property
    def ok(self) -> bool:
        """One detected event per true change, same leg and kind, each within the tolerance."""
        return (
            self.true_events == self.detected_events == self.matched
            and self.worst_error_s <= TOLERANCE_S
        )


def _true_changes(walker: Walker, seconds: float) -> tuple[list[tuple[float, str, str]], int]:
    """Step tick by tick; return the simulator's contact changes per foot and the blips merged."""
    states: dict[str, list[tuple[float, bool]]] = {side: [] for side in SIDES}
    before = walker.plates.true_contact(walker.model, walker.data)
    while walker.time < seconds and not walker.fell:
        walker.step(1)
        now = walker.plates.true_contact(walker.model, walker.data)
        for i, side in enumerate(SIDES):
            if now[i] != before[i]:
                states[side].append((walker.time, bool(now[i])))
        before = now
    changes, blips = [], 0
    for side, runs in states.items():
        kept: list[tuple[float, bool]] = []
        for k, (t, on) in enumerate(runs):
            end = runs[k + 1][0] if k + 1 < len(runs) else seconds
            if end - t < BLIP_S:
                blips += 1
                continue
            if kept and kept[-1][1] == on:
                continue
            kept.append((t, on))
        changes += [(t, side, "heel_strike" if on else "toe_off") for t, on in kept]
    return sorted(changes), blips


def check_events(walker: Walker, seconds: float) -> EventCheck:
    """Walk `walker` for `seconds` and compare its force-plate events with true contacts."""
    true, blips = _true_changes(walker, seconds)
    true = [c for c in true if c[0] > 1.0]
    detected = [(e.time, e.side, e.kind) for e in walker.events if e.time > 1.0]
    matched, worst = 0, 0.0
    for (t_det, side_det, kind_det), (t_true, side_true, kind_true) in zip(
        detected, true, strict=False
    ):
        if (side_det, kind_det) != (side_true, kind_true):
            break
        matched += 1
        worst = max(worst, abs(t_det - t_true))
    return EventCheck(len(true), len(detected), blips, matched, worst)
