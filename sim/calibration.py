"""Per-subject calibrations of the tracking person: where they are kept and how a walk finds them.

The tracking person's gains (`sim.person.TrackingGains`) are dimensionless and shared by all
subjects, who walk inside the accepted gait ranges of `physiology.md` on them, some only just.
`sim.calibrate` searches a few of the gains per subject for the least effortful gait that lies
inside the ranges with a margin, and stores the result as a `Calibration`. Every walker of that
subject then walks with the calibrated gains (`gains_for`, called by `sim.walker.Walker`):

1. the calibration shipped in the package (``sim/calibrations/subject-NNNN.json``, subjects
   0-15), if it was computed under the present key;
2. else one cached by ``bilo calibrate`` under ``<cache>/calibrations/<key>/``
   (`sim.provenance.default_cache_dir`);
3. else the shared gains (with a `StaleCalibrationWarning` where a shipped calibration exists
   under another key: a physics source was edited and the files are not re-keyed yet).

The key (`key`) is the physics digest (`sim.provenance.physics_digest`) and the search's own code
(`sim.provenance.code_text`: its comments and docstrings left out), so that a calibration found for
other physics or by another search is never used: the subject is then back on the shared gains until
calibrated again. A landscape's key includes the gains its subject walks with
(`sim.landscape.code_key`).
"""

import hashlib
import json
import math
import warnings
from dataclasses import asdict, dataclass, fields, replace
from importlib import resources
from pathlib import Path
from typing import Any

from bilo.errors import ConfigError
from bilo.validation import check_int
from sim.person import TrackingGains
from sim.provenance import code_text, default_cache_dir, physics_digest, read_cached, write_cached

SHIPPED = "calibrations"


@dataclass(frozen=True)
class Calibration:
    """One subject's calibrated gains and what the search measured.

    Attributes:
        subject: subject number.
        key: the key it was computed under (`key`).
        factors: each calibrated gain over its shared value.
        gains: the whole gain set the subject walks with.
        figures: the unassisted gait figures of the calibration walk with these gains.
        cost: the search's cost of these gains (0: every figure inside its target, no fall).
        start_cost: the same cost of the shared gains.
        evaluations: candidates walked.
        search: the settings of the search (`sim.calibrate.CalibrationConfig`).
    """

    subject: int
    key: str
    factors: dict[str, float]
    gains: TrackingGains
    figures: dict[str, float]
    cost: float
    start_cost: float
    evaluations: int
    search: dict[str, Any]

    def to_json(self) -> dict[str, Any]:
        out = asdict(self)
        out["gains"] = asdict(self.gains)
        return out

    @classmethod
    def from_json(cls, data: dict[str, Any]) -> "Calibration":
        try:
            values = dict(data)
            values["gains"] = TrackingGains(**data["gains"])
            return cls(**values)
        except (KeyError, TypeError) as err:
            raise ConfigError(f"not a calibration of this version: {err}") from err


def key() -> str:
    """A digest of what a calibration depends on: the physics and the search's code."""
    digest = hashlib.sha256()
    physics_digest(digest)
    digest.update(code_text((resources.files("sim") / "calibrate.py").read_text()).encode())
    return digest.hexdigest()[:16]


def file_name(subject: int) -> str:
    return f"subject-{check_int('subject', subject, 0):04d}.json"


def cached_path(subject: int, cache_dir: Path | None = None, under: str | None = None) -> Path:
    """Where subject's calibration is cached under the key `under` (default: the present)."""
    return (cache_dir or default_cache_dir()) / SHIPPED / (under or key()) / file_name(subject)


def _shipped_data(subject: int) -> dict[str, Any] | None:
    """The file shipped in the package for `subject`, whatever its key; None if none."""
    entry = resources.files("sim") / SHIPPED / file_name(subject)
    return json.loads(entry.read_text()) if entry.is_file() else None


def shipped(subject: int, under: str | None = None) -> Calibration | None:
    """The calibration shipped in the package for `subject`, if computed under the key."""
    data = _shipped_data(subject)
    if data is None or data.get("key") != (under or key()):
        return None
    return Calibration.from_json(data)


def cached(
    subject: int, cache_dir: Path | None = None, under: str | None = None
) -> Calibration | None:
    """The calibration cached for `subject` under the key (default: the present), if any."""
    return read_cached(cached_path(subject, cache_dir, under), Calibration.from_json)


def find(subject: int, cache_dir: Path | None = None) -> Calibration | None:
    """The subject's calibration under the present key, shipped or cached; None if none."""
    present = key()
    return shipped(subject, present) or cached(subject, cache_dir, present)


def store(calibration: Calibration, cache_dir: Path | None = None) -> Path | None:
    """Cache a calibration (atomically) where `find` looks for it; its path, or None (with a
    `sim.provenance.CacheWarning`) where the cache cannot be written."""
    return write_cached(
        cached_path(calibration.subject, cache_dir, calibration.key), calibration.to_json()
    )


class StaleCalibrationWarning(UserWarning):
    """A subject's shipped calibration was computed under other code: it walks the shared gains."""


def gains_for(subject: int, cache_dir: Path | None = None) -> TrackingGains:
    """The gains subject `subject` walks with: its calibration's, else the shared ones, with a
    `StaleCalibrationWarning` where a shipped calibration is only stale (an edit of a physics
    source does that until the files are re-keyed: the walks then differ from the shipped
    landscapes' without an error)."""
    found = find(subject, cache_dir)
    if found is not None:
        return found.gains
    stale = _shipped_data(subject)
    if stale is not None:
        # Python's warning filter shows each subject's message once per process, not per walker.
        warnings.warn(
            f"subject {subject}'s shipped calibration was computed under key "
            f"{stale.get('key')}, not the present code's {key()}: it "
            "walks the shared gains until re-keyed (experiments/landscapes/rekey.py) or "
            "calibrated again",
            StaleCalibrationWarning,
            stacklevel=2,
        )
    return TrackingGains()


def scaled_gains(
    subject: int, log_factors: dict[str, float], cache_dir: Path | None = None
) -> TrackingGains:
    """The subject's own gains (`gains_for`), each one named in `log_factors` times exp(factor):
    how a search over factors common to all subjects (`experiments/gait_search/frontier.py`)
    applies one candidate to every subject's calibration."""
    base = gains_for(subject, cache_dir)
    return replace(base, **{n: getattr(base, n) * math.exp(f) for n, f in log_factors.items()})


def frontier_factors(path: Path) -> dict[str, float]:
    """The log factors of a frontier search's result file (its ``log_factors``), each naming a
    field of `TrackingGains`: what `scaled_gains` takes."""
    names = {f.name for f in fields(TrackingGains)}
    try:
        log_factors = json.loads(path.read_text())["log_factors"]
        unknown = sorted(set(log_factors) - names)
        factors = {n: float(f) for n, f in log_factors.items()}
    except (OSError, ValueError, KeyError, TypeError, AttributeError) as exc:
        raise ConfigError(f"factors: {path} is not a frontier result ({exc!r})") from None
    if unknown:
        raise ConfigError(f"factors: {path} names no such gains: {', '.join(unknown)}")
    return factors
