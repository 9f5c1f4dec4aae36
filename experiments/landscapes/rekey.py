"""Re-key the shipped landscapes after a code change that leaves the default physics as it was.

The cache key (`sim.landscape.code_key`) hashes the code of every physics module (comments and
docstrings aside, `sim.provenance.code_text`), so any edit of it, even one that the default walker
never runs (a second person model, an optional argument) or one that only makes it faster, makes the
shipped landscapes stale, and re-measuring all of them takes an hour on 2 cores. This script
re-measures the onset landscape and the surface of the subjects given, compares every number bit for
bit, and only if all agree writes the new key into every shipped file. It compares with one of two
things:

    python experiments/landscapes/rekey.py --subjects 0 7          # the shipped files
    python experiments/landscapes/rekey.py --against HEAD~1 --subjects 20

The first compares with the shipped files themselves. That holds on one machine and one set of
library builds only: on the container of 2026-12-20 (AVX2 without AVX-512, numpy 2.4.6, numba
0.68.1) the unchanged code measured subject 0's reflex landscape within 0.01 W/kg of the shipped
one and subject 16's tracking landscape differently too, not bit for bit, as another CPU's vector
code or another build rounds differently and a walk parts from the shipped one. There it refuses.

The second, `--against REV`, compares with the code of git revision REV measured on this machine
(a worktree of REV, in a second process beside this one): the question is then whether the two
codes walk alike, which every machine answers. Where they do, each shipped file whose key was
current at REV, and each shipped calibration (`sim.calibration`) current at REV, takes the
present key; the files stale at REV already are named and left alone. The calibrated subjects
are re-keyed with the rest, because a calibration's search walks the same physics, but cannot
be the ones measured here (at REV they walk their calibration, here the shared gains until it
is re-keyed). The landscapes say nothing of the search itself: where the code of
`sim/calibrate.py` (`sim.provenance.code_text`) differs from REV's, the calibrations are
re-keyed only with ``--calibration N``, which searches subject N again with both codes (its
shipped search settings, one worker each, several minutes) and needs the two identical:

    python experiments/landscapes/rekey.py --against HEAD --subjects 20 --calibration 0

In the first mode, subjects walking with gains of their own (`sim.calibration`) are left to
``ship.py --only``: their key holds their gains, and the subjects checked here must not be among
them.

Either mode re-keys the default walker's files of each person only. The files of a walker with
other options (held on the belt, its device fitted otherwise: ``belt1-slack15-subject-N``,
`sim.landscape.file_name`) walk other physics than the subjects measured here, so they are named
and left to ``ship.py`` (whose docstring has their command; minutes, not an hour).
"""

import argparse
import json
import os
import subprocess
import sys
import tempfile
from importlib import resources
from pathlib import Path
from typing import Any

# ship.py, beside this script (on the path when it is run).
from ship import PACKAGE_DIR, shipped_files

from bilo import records
from sim import calibration, landscape
from sim.calibrate import CalibrationConfig, calibrate
from sim.landscape import Config, LandscapeConfig, Measured, SurfaceConfig
from sim.provenance import code_text
from sim.subjects import subject

REPO = PACKAGE_DIR.parents[1]
# Run by the interpreter of this process inside the worktree of REV (the code there, on
# PYTHONPATH, ahead of the installed package): measures what it is asked and reports the keys
# that REV's code gives the shipped files and calibrations.
AT_REVISION = """
import json, sys
from importlib import resources
import sim
from sim import calibration, landscape
from sim.landscape import LandscapeConfig, SurfaceConfig
from sim.subjects import subject
persons, subjects, shipped, tree, search = json.loads(sys.argv[1])
for package in ("sim", "sim.models"):
    found = str(resources.files(package))
    if not found.startswith(tree):
        sys.exit(f"{package} was imported from {found}, not from the worktree {tree}")
out = {"calibration_key": calibration.key(), "measured": {}, "keys": {}}
for person in persons:
    walks = LandscapeConfig(person=person)
    for config in (walks, SurfaceConfig(walks=walks)):
        for number in subjects:
            if isinstance(config, SurfaceConfig):
                measured = landscape.compute_surface(subject(number), config)
            else:
                measured = landscape.compute(subject(number), config)
            out["measured"][landscape.file_name(number, config)] = measured.to_json()
        for number in shipped:
            out["keys"][landscape.file_name(number, config)] = landscape.code_key(config, number)
if search is not None:
    from sim.calibrate import CalibrationConfig, calibrate
    out["calibration"] = calibrate(search[0], CalibrationConfig(**search[1])).to_json()
json.dump(out, sys.stdout)
"""


def _without_key(data: dict[str, object]) -> dict[str, object]:
    return {k: v for k, v in data.items() if k != "key"}


def _measure(number: int, config: Config) -> Measured:
    if isinstance(config, SurfaceConfig):
        return landscape.compute_surface(subject(number), config)
    return landscape.compute(subject(number), config)


def _as_shipped(data: dict[str, Any]) -> dict[str, object]:
    """A result as the shipped files hold it: a round trip through JSON, key left out."""
    return _without_key(json.loads(json.dumps(data)))


def _fresh(number: int, config: Config) -> dict[str, object]:
    return _as_shipped(_measure(number, config).to_json())


def _search_settings(calibrations: Path, number: int) -> dict[str, Any]:
    """Subject `number`'s shipped search settings, on one worker (a core for each code)."""
    search = json.loads((calibrations / calibration.file_name(number)).read_text())["search"]
    return {**search, "workers": 1}


def _searched(number: int, settings: dict[str, Any]) -> dict[str, object]:
    return _as_shipped(calibrate(number, CalibrationConfig(**settings)).to_json())


def _configs(persons: list[str]) -> list[Config]:
    configs: list[Config] = []
    for person in persons:
        walks = LandscapeConfig(person=person)
        configs += [walks, SurfaceConfig(walks=walks)]
    return configs


def against_shipped(persons: list[str], subjects: list[int]) -> int:
    configs = _configs(persons)
    # Every file checked before any is re-keyed.
    for config in configs:
        for number in subjects:
            path = PACKAGE_DIR / landscape.file_name(number, config)
            if _fresh(number, config) != _without_key(json.loads(path.read_text())):
                print(f"{path.name}: differs from a fresh measurement; ship again", file=sys.stderr)
                return 1
            print(f"{path.name}: identical to a fresh measurement")
    stale = set()
    for config in configs:
        shared = landscape.code_key(config)
        done = 0
        for path in shipped_files(config):
            data = json.loads(path.read_text())
            # A subject with gains of its own walks another person: measure it anew (ship.py).
            if landscape.code_key(config, data["subject"]) != shared:
                stale.add(data["subject"])
                continue
            data["key"] = shared
            records.write_json(path, data)
            done += 1
        kind = landscape.file_name(0, config).removesuffix("-0000.json")
        print(f"{done} {kind} files now carry key {shared}")
    if stale:
        subjects_left = " ".join(str(n) for n in sorted(stale))
        print(f"calibrated subjects, not re-keyed: ship.py --only {subjects_left}", file=sys.stderr)
    return 0


def against_revision(
    revision: str, persons: list[str], subjects: list[int], searched: int | None
) -> int:
    configs = _configs(persons)
    calibrations = PACKAGE_DIR.parent / calibration.SHIPPED
    calibrated = [n for n in subjects if (calibrations / calibration.file_name(n)).is_file()]
    if calibrated and "tracking" in persons:
        print(
            f"subjects {calibrated} have calibrations of their own: measure others", file=sys.stderr
        )
        return 2
    settings: dict[str, Any] = {}
    if searched is not None:
        if not (calibrations / calibration.file_name(searched)).is_file():
            print(f"subject {searched} has no shipped calibration to search again", file=sys.stderr)
            return 2
        settings = _search_settings(calibrations, searched)
    shipped = sorted(
        {json.loads(path.read_text())["subject"] for c in configs for path in shipped_files(c)}
    )
    with tempfile.TemporaryDirectory() as tmp:
        tree = Path(tmp) / "tree"
        subprocess.run(
            ["git", "-C", str(REPO), "worktree", "add", "--detach", str(tree), revision],
            check=True,
            capture_output=True,
        )
        try:
            search_changed = code_text((tree / "sim" / "calibrate.py").read_text()) != code_text(
                (resources.files("sim") / "calibrate.py").read_text()
            )
            if search_changed and searched is None and "tracking" in persons:
                print(
                    f"the code of sim/calibrate.py differs from {revision}'s: re-keying the "
                    "calibrations needs --calibration N (searches subject N with both codes)",
                    file=sys.stderr,
                )
                return 2
            # The installed package maps sim.models to models/ (pyproject.toml); the worktree's
            # own, on PYTHONPATH, finds it through this link.
            (tree / "sim" / "models").symlink_to(tree / "models")
            search = None if searched is None else [searched, settings]
            request = json.dumps([persons, subjects, shipped, str(tree), search])
            old = subprocess.Popen(
                [sys.executable, "-c", AT_REVISION, request],
                cwd=tree,
                env={**os.environ, "PYTHONPATH": str(tree)},
                stdout=subprocess.PIPE,
                text=True,
            )
            # Measured here meanwhile: the two processes take a core each.
            fresh = {landscape.file_name(n, c): _fresh(n, c) for c in configs for n in subjects}
            found = None if searched is None else _searched(searched, settings)
            out, _ = old.communicate()
        finally:
            subprocess.run(
                ["git", "-C", str(REPO), "worktree", "remove", "--force", str(tree)], check=True
            )
    if old.returncode != 0:
        print(f"measuring at {revision} failed (exit {old.returncode})", file=sys.stderr)
        return 1
    before = json.loads(out)
    for name, measured in fresh.items():
        if measured != _without_key(before["measured"][name]):
            print(
                f"{name}: the code at {revision} measures it otherwise; ship again", file=sys.stderr
            )
            return 1
        print(f"{name}: identical to the measurement at {revision}")
    if searched is not None:
        name = calibration.file_name(searched)
        if found != _without_key(before["calibration"]):
            print(
                f"{name}: the search at {revision} finds it otherwise; ship again", file=sys.stderr
            )
            return 1
        print(f"{name}: searched again, identical to the search at {revision}")
    left: list[str] = []
    if "tracking" in persons:
        done = 0
        for path in sorted(calibrations.glob("subject-*.json")):
            data = json.loads(path.read_text())
            if data["key"] != before["calibration_key"]:
                left.append(path.name)
                continue
            data["key"] = calibration.key()
            records.write_json(path, data)
            done += 1
        print(f"{done} calibrations now carry key {calibration.key()}")
    # After the calibrations: a calibrated subject's key holds the gains it now finds.
    for config in configs:
        done = 0
        for path in shipped_files(config):
            data = json.loads(path.read_text())
            if data["key"] != before["keys"][path.name]:
                left.append(path.name)
                continue
            data["key"] = landscape.code_key(config, data["subject"])
            records.write_json(path, data)
            done += 1
        kind = landscape.file_name(0, config).removesuffix("-0000.json")
        print(f"{done} {kind} files re-keyed")
    if left:
        print(f"stale at {revision} already, left alone: {' '.join(left)}", file=sys.stderr)
    return 0


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--subjects", type=int, nargs="+", default=[0, 7])
    parser.add_argument(
        "--persons", nargs="+", choices=("tracking", "reflex"), default=["tracking", "reflex"]
    )
    parser.add_argument(
        "--against",
        metavar="REV",
        help="compare with the code of this git revision on this machine, not the shipped files",
    )
    parser.add_argument(
        "--calibration",
        type=int,
        metavar="N",
        help="with --against: search calibrated subject N again with both codes (needed where "
        "sim/calibrate.py's code changed)",
    )
    args = parser.parse_args()
    if args.calibration is not None and args.against is None:
        parser.error("--calibration needs --against")
    if args.against is not None:
        done = against_revision(args.against, args.persons, args.subjects, args.calibration)
    else:
        done = against_shipped(args.persons, args.subjects)
    if done == 0:
        _name_the_walker_variants(args.persons)
    return done


def _name_the_walker_variants(persons: list[str]) -> None:
    """Say which shipped files this script left alone: those of no default walker's kind."""
    ours = {path for config in _configs(persons) for path in shipped_files(config)}
    left = sorted(path.name for path in PACKAGE_DIR.glob("*.json") if path not in ours)
    if left:
        print(
            f"{len(left)} files of other walkers or persons not re-keyed, for ship.py: "
            f"{left[0]} ... {left[-1]}",
            file=sys.stderr,
        )


if __name__ == "__main__":
    sys.exit(main())
