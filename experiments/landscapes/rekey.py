"""Re-key the shipped landscapes after a code change that leaves the default physics as it was.

The cache key (`sim.landscape.code_key`) hashes every physics module, so any edit there, even one
that the default walker never runs (a second person model, an optional argument), makes the
shipped landscapes stale, and re-measuring all of them takes an hour on 2 cores. This script
re-measures the onset landscape and the surface of the subjects given, compares every number with
the shipped file bit for bit, and only if all agree writes the new key into every shipped file:

    python experiments/landscapes/rekey.py --subjects 0 7     # both persons' landscapes

The simulation is deterministic, so a change that alters the physics of any subject shows in
these; where one differs, nothing is written and the landscapes must be shipped again
(`ship.py`). Deterministic on one machine and one set of library builds, that is: on the
container of 2026-12-20 (AVX2 without AVX-512, numpy 2.4.6, numba 0.68.1) the unchanged code
measured subject 0's reflex landscape within 0.01 W/kg of the shipped one and subject 16's
tracking landscape differently too, not bit for bit, as another CPU's vector code or another
build rounds differently and a walk parts from the shipped one. There this script refuses.
Subjects walking with gains of their own (`sim.calibration`) are left to
``ship.py --only``: their key holds their gains, and the subjects checked here must not be among
them.
"""

import argparse
import json
import sys

# ship.py, beside this script (on the path when it is run).
from ship import PACKAGE_DIR, shipped_files

from bilo import records
from sim import landscape
from sim.landscape import Config, LandscapeConfig, Measured, SurfaceConfig
from sim.subjects import subject


def _without_key(data: dict[str, object]) -> dict[str, object]:
    return {k: v for k, v in data.items() if k != "key"}


def _measure(number: int, config: Config) -> Measured:
    if isinstance(config, SurfaceConfig):
        return landscape.compute_surface(subject(number), config)
    return landscape.compute(subject(number), config)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--subjects", type=int, nargs="+", default=[0, 7])
    parser.add_argument(
        "--persons", nargs="+", choices=("tracking", "reflex"), default=["tracking", "reflex"]
    )
    args = parser.parse_args()
    configs: list[Config] = []
    for person in args.persons:
        walks = LandscapeConfig(person=person)
        configs += [walks, SurfaceConfig(walks=walks)]
    # Every file checked before any is re-keyed.
    for config in configs:
        for number in args.subjects:
            path = PACKAGE_DIR / landscape.file_name(number, config)
            shipped = json.loads(path.read_text())
            # A round trip through JSON, as the shipped file was written.
            fresh = json.loads(json.dumps(_measure(number, config).to_json()))
            if _without_key(fresh) != _without_key(shipped):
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
        subjects = " ".join(str(n) for n in sorted(stale))
        print(f"calibrated subjects, not re-keyed: ship.py --only {subjects}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
