"""What a cached result of the simulation was computed with: the physics sources and the cache.

Landscapes (`sim.landscape`) and calibrations (`sim.calibration`) are expensive, so they are
shipped and cached under a key of everything that shapes them. `physics_digest` feeds that
common part into a hash: the `sim` sources that shape a walk, the MJCF models and MuJoCo's
version. Editing a source listed in `NOT_PHYSICS` leaves every key as it was, and so does
editing the comments and docstrings of any source: a source enters as its code
(`code_text`), so that mending the text beside the physics does not cost the hours of walking
that measuring everything again takes. Any other edit, of layout too (blank lines and
trailing spaces aside), changes the keys.

The cache is a convenience, never a condition: a cached file that cannot be read is computed
again, and a result that cannot be cached is still used, each with a `CacheWarning` naming the
file (`read_cached`, `write_cached`).
"""

import functools
import hashlib
import io
import json
import os
import tokenize
import warnings
from collections.abc import Callable, Mapping
from importlib import resources
from pathlib import Path
from typing import Any, TypeVar

import mujoco

from bilo import records

# Sources that do not shape a walk: editing them must not invalidate the caches. The
# calibration modules are among them because a calibration enters a landscape's key as the
# gains it gives (`sim.landscape.code_key`), not as source.
NOT_PHYSICS = frozenset(
    {
        "__init__.py",
        "backend.py",
        "calibrate.py",
        "calibration.py",
        "commands.py",
        "eventcheck.py",
        "gym_env.py",
        "provenance.py",
        "recording.py",
        "smoothing.py",
        "surrogate.py",
        "walk.py",
    }
)


# Tokens that are not code: looking back for a statement's start or on for its end skips them.
_LAYOUT = frozenset({tokenize.COMMENT, tokenize.NL})
_STATEMENT_START = frozenset({tokenize.NEWLINE, tokenize.INDENT, tokenize.DEDENT})


def _is_plain_string(token: tokenize.TokenInfo) -> bool:
    if token.type != tokenize.STRING:
        return False
    # An f-string evaluates what it holds (and tokenizes into parts from Python 3.12 on).
    quote = min(token.string.find(q) for q in "'\"" if q in token.string)
    return "f" not in token.string[:quote].lower()


# Keyed by the source's text, so an edited source is read anew; a walker asks for the keys each
# time it is built (its calibration), and tokenizing every physics source takes about 0.13 s.
@functools.lru_cache(maxsize=64)
def code_text(source: str) -> str:
    """`source` without its comments and docstrings, trailing spaces and blank lines.

    A docstring here is any statement that is only a string literal (implicitly concatenated
    literals included; an f-string is not one): Python evaluates such a statement to nothing, so
    taking it out leaves the code's behaviour as it was. Comments and such strings are found by
    the tokenizer, so a ``#`` or quotes inside a string literal stay. The rest is kept as written,
    line by line.
    """
    tokens = list(tokenize.generate_tokens(io.StringIO(source).readline))
    cuts: list[tuple[tuple[int, int], tuple[int, int]]] = []
    previous: int | None = None
    i = 0
    while i < len(tokens):
        token = tokens[i]
        if token.type == tokenize.COMMENT:
            cuts.append((token.start, token.end))
        if token.type in _LAYOUT:
            i += 1
            continue
        if previous in _STATEMENT_START | {None} and _is_plain_string(token):
            j = i
            while _is_plain_string(tokens[j]) or tokens[j].type in _LAYOUT:
                j += 1
            if tokens[j].type in (tokenize.NEWLINE, tokenize.ENDMARKER):
                cuts.extend((t.start, t.end) for t in tokens[i:j] if t.type != tokenize.NL)
                i = j
                continue
        previous = token.type
        i += 1
    lines = source.splitlines(keepends=True)
    # Cut from the end so that earlier positions stay valid.
    for (row, col), (end_row, end_col) in sorted(cuts, reverse=True):
        lines[row - 1 : end_row] = [lines[row - 1][:col] + lines[end_row - 1][end_col:]]
    kept = (line.rstrip() for line in "".join(lines).splitlines())
    return "\n".join(line for line in kept if line) + "\n"


def physics_digest(digest: "hashlib._Hash") -> None:
    """Feed the physics sources' code (`code_text`), the models and MuJoCo's version into
    `digest`."""
    package = resources.files("sim")
    for entry in sorted(package.iterdir(), key=lambda e: e.name):
        if entry.name.endswith(".py") and entry.name not in NOT_PHYSICS:
            digest.update(entry.name.encode() + b"\0" + code_text(entry.read_text()).encode())
    for entry in sorted(resources.files("sim.models").iterdir(), key=lambda e: e.name):
        if entry.name.endswith(".xml"):
            digest.update(entry.name.encode() + b"\0" + entry.read_bytes())
    digest.update(mujoco.__version__.encode())


def default_cache_dir() -> Path:
    """``$BILO_CACHE_DIR``, else ``$XDG_CACHE_HOME/bilo``, else ``~/.cache/bilo``."""
    if "BILO_CACHE_DIR" in os.environ:
        return Path(os.environ["BILO_CACHE_DIR"])
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "bilo"


T = TypeVar("T")


class CacheWarning(UserWarning):
    """A file of the cache could not be read or written; the result is computed again, or used
    without being cached."""


def read_cached(path: Path, parse: Callable[[dict[str, Any]], T]) -> T | None:
    """The result cached at `path`, parsed; None if there is none, and None with a
    `CacheWarning` if the file cannot be read or parsed (a write cut short by a full disk, an
    edit by hand), so that the caller computes it again and overwrites it."""
    if not path.exists():
        return None
    try:
        return parse(json.loads(path.read_text()))
    except (OSError, ValueError, KeyError, TypeError, AttributeError) as exc:
        warnings.warn(
            f"cannot read the cached file {str(path)!r} ({type(exc).__name__}: {exc}); "
            "computing it again",
            CacheWarning,
            stacklevel=2,
        )
        return None


def write_cached(path: Path, obj: Mapping[str, Any]) -> Path | None:
    """Cache `obj` at `path` (atomically); the path, or None with a `CacheWarning` if it cannot
    be written (a cache folder that is read-only or not a folder): the result in hand is still
    good, only the next process will compute it again."""
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        records.write_json(path, obj)
    except OSError as exc:
        warnings.warn(
            f"cannot cache {str(path)!r} ({type(exc).__name__}: {exc}); going on without the "
            "cache (set BILO_CACHE_DIR to a writable folder to keep it)",
            CacheWarning,
            stacklevel=2,
        )
        return None
    return path
