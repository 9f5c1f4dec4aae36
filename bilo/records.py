"""Run records: nothing a run measured is ever lost.

A run's folder holds ``config.json`` (written before the first breath), ``breaths.jsonl`` (one
JSON object per breath, appended and flushed as each breath arrives, so a crash or a kill keeps
every breath up to the last one), ``summary.json`` (written atomically at the end), and for a
simulated subject ``truth.json`` (its noise-free landscape, so that figures can be drawn from the
folder alone).
"""

import json
import os
import shutil
import threading
from collections.abc import Iterable, Iterator, Mapping
from datetime import UTC, datetime
from pathlib import Path
from types import TracebackType
from typing import Any, TextIO

from bilo.errors import ConfigError, RunError

CONFIG = "config.json"
BREATHS = "breaths.jsonl"
SUMMARY = "summary.json"
TRUTH = "truth.json"
# Bytes read at a time, from the end, to find where a record file's cut last line begins.
_TAIL_CHUNK = 4096


RUNS_ROOT = Path("bilo-runs")


def default_dir(label: str) -> Path:
    """``bilo-runs/<UTC time>-<label>``, with a numeric suffix if that folder exists already."""
    stamp = datetime.now(UTC).strftime("%Y%m%d-%H%M%S")
    base = RUNS_ROOT / f"{stamp}-{label}"
    path, n = base, 1
    while path.exists():
        n += 1
        path = base.with_name(f"{base.name}-{n}")
    return path


def prepare_dir(path: Path) -> Path:
    """Create a fresh run folder; an existing folder with records in it is refused."""
    if path.exists() and not path.is_dir():
        raise ConfigError(f"out dir {str(path)!r} is a file; choose a new or empty folder")
    if path.exists() and any(path.iterdir()):
        raise ConfigError(f"out dir {str(path)!r} already exists and is not empty; choose another")
    try:
        path.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise RunError(f"cannot create out dir {str(path)!r}: {exc}") from exc
    return path


def discard_unmeasured(path: Path) -> bool:
    """Remove a run's or a study's folder, made by this process, if no breath was recorded in it
    (a bad argument found only once the backend was built); whether it was removed. A folder
    with any breath below it is kept whole: a run never loses data."""
    if any(p.stat().st_size > 0 for p in path.rglob(BREATHS)):
        return False
    shutil.rmtree(path)
    return True


def write_json(path: Path, obj: Mapping[str, Any]) -> None:
    """Write a JSON file atomically (a reader never sees half a file)."""
    text = json.dumps(obj, indent=2, allow_nan=False) + "\n"
    # A temporary file of each writer's own beside the target: two processes writing the same
    # file (two studies filling one cache) must not write into one another's half. Named by
    # process and thread rather than made by `tempfile`, whose files are private to their owner,
    # so that the result keeps the permissions any file written here gets.
    tmp = path.with_name(f".{path.name}.{os.getpid()}.{threading.get_ident()}.tmp")
    try:
        with tmp.open("w") as out:
            out.write(text)
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


class RecordWriter:
    """Appends one JSON line per record to a file and flushes it at once.

    Args:
        path: the JSON-lines file (created, or appended to).
        fsync: also force each line to disk (survives power loss, not just a crash; slower).
    """

    def __init__(self, path: Path, *, fsync: bool = False) -> None:
        self.path = path
        self._fsync = fsync
        _drop_cut_line(path)
        self._file: TextIO = path.open("a", encoding="utf-8")
        self.count = 0

    def append(self, record: Mapping[str, Any]) -> None:
        self._file.write(json.dumps(record, allow_nan=False) + "\n")
        self._file.flush()
        if self._fsync:
            os.fsync(self._file.fileno())
        self.count += 1

    def close(self) -> None:
        self._file.close()

    def __enter__(self) -> "RecordWriter":
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.close()


def _drop_cut_line(path: Path) -> None:
    """Cut a final line a crash left without its newline, so that lines appended on resuming
    do not join it into one that no reader can parse."""
    if not path.exists():
        return
    with path.open("rb+") as handle:
        end = handle.seek(0, os.SEEK_END)
        if end == 0:
            return
        handle.seek(end - 1)
        if handle.read(1) == b"\n":
            return
        # Only the cut line's bytes are read: a long run's record file is not read whole.
        start = end
        while start > 0:
            size = min(_TAIL_CHUNK, start)
            start -= size
            handle.seek(start)
            newline = handle.read(size).rfind(b"\n")
            if newline >= 0:
                handle.truncate(start + newline + 1)
                return
        handle.truncate(0)


def collect(rows: Iterable[dict[str, Any]], path: Path | None) -> list[dict[str, Any]]:
    """Every row of `rows`, each appended to a fresh JSON-lines file at `path` (replacing any
    file there) the moment it comes, so an interrupted study keeps what it did; no file if
    `path` is None."""
    if path is None:
        return list(rows)
    path.unlink(missing_ok=True)
    kept = []
    with RecordWriter(path) as writer:
        for row in rows:
            writer.append(row)
            kept.append(row)
    return kept


def read_json(path: Path) -> Any:
    """A record file's JSON; `RunError` naming the file where it cannot be read or parsed."""
    try:
        return json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError) as exc:
        raise RunError(f"cannot read {str(path)!r}: {exc}") from exc


def read_records(path: Path) -> Iterator[dict[str, Any]]:
    """The records of a JSON-lines file; a final line cut short by a crash is skipped, any other
    line that is not JSON is a `RunError` naming the file and the line."""
    with path.open(encoding="utf-8") as handle:
        for number, line in enumerate(handle, start=1):
            if not line.endswith("\n"):
                return
            try:
                yield json.loads(line)
            except ValueError as exc:
                raise RunError(f"{str(path)!r}, line {number}, is not a record: {exc}") from exc
