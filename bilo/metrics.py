r"""How well a session went, from its breath records and the subject's ground truth.

Two figures a simulated study can give beyond the final error (issue 8):

* time to come within `tolerance` of the optimum: the earliest session time after which the
  recommendation :math:`p_k` stays within `tolerance` of the true optimum :math:`p^*` to the end
  (None when the final recommendation is not within it); with several parameters the distance
  is Euclidean, in stride phase like the parameters themselves (`bilo.parameters`);
* metabolic regret: the integrated excess of the true net cost over the optimum's,
  :math:`\sum_i h_i \, (x(p_i) - x(p^*))` in J/kg, over the settings :math:`p_i` actually applied
  (exploration included), i.e. the energy the session cost the subject beyond walking at the
  optimum all along.
"""

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from bilo.backend import GroundTruth

TOLERANCE = 0.05


def settings_of(rows: Sequence[Mapping[str, Any]], key: str) -> np.ndarray:
    """The records' settings under `key` as an array of shape (n, number of parameters)."""
    return np.array([np.atleast_1d(r[key]) for r in rows], dtype=float)


def time_to_within(
    rows: Sequence[Mapping[str, Any]],
    optimum: float | Sequence[float],
    tolerance: float = TOLERANCE,
) -> float | None:
    """Minutes until p_k is within `tolerance` of `optimum` for good; None if never."""
    if not rows:
        return None
    distance = np.linalg.norm(settings_of(rows, "p_k") - np.atleast_1d(optimum), axis=1)
    outside = distance > tolerance
    if outside[-1]:
        return None
    last_outside = np.flatnonzero(outside)
    if last_outside.size == 0:
        return 0.0
    return float(rows[int(last_outside[-1])]["t_s"]) / 60.0


def regret(rows: Sequence[Mapping[str, Any]], truth: GroundTruth) -> float:
    """The session's metabolic regret in J/kg (see the module docstring)."""
    if not rows:
        return 0.0
    settings = settings_of(rows, "p_i")
    h = np.array([r["h_s"] for r in rows], dtype=float)
    best = float(truth.cost(truth.optimum)[0])
    return float(np.sum(h * (truth.cost(settings) - best)))


def session_metrics(
    rows: Sequence[Mapping[str, Any]], truth: GroundTruth | None
) -> dict[str, float | None]:
    """The summary keys ``time_to_within_005_min`` and ``regret_j_per_kg`` (None on hardware)."""
    if truth is None:
        return {"time_to_within_005_min": None, "regret_j_per_kg": None}
    return {
        "time_to_within_005_min": time_to_within(rows, truth.optimum),
        "regret_j_per_kg": regret(rows, truth),
    }
