"""What a cached result of the simulation was computed with: the physics sources and the cache.

Landscapes (`sim.landscape`) and calibrations (`sim.calibration`) are expensive, so they are
shipped and cached under a key of everything that shapes them. `physics_digest` feeds that
common part into a hash: the `sim` sources that shape a walk, the MJCF models and MuJoCo's
version. Editing a source listed in `NOT_PHYSICS` leaves every key as it was.
"""

import hashlib
import os
from importlib import resources
from pathlib import Path

import mujoco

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


def physics_digest(digest: "hashlib._Hash") -> None:
    """Feed the physics sources, the models and MuJoCo's version into `digest`."""
    package = resources.files("sim")
    for entry in sorted(package.iterdir(), key=lambda e: e.name):
        if entry.name.endswith(".py") and entry.name not in NOT_PHYSICS:
            digest.update(entry.name.encode() + b"\0" + entry.read_bytes())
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
