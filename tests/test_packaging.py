"""The wheel ships every package: `pip install .` must work, not only `pip install -e .`."""

import tomllib
from pathlib import Path

ROOT = Path(__file__).parents[1]


def _declared() -> set[str]:
    config = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]
    if "packages" in config and isinstance(config["packages"], list):
        return set(config["packages"])
    include = config["packages"]["find"]["include"]
    tops = {pattern.rstrip("*") for pattern in include}
    return {p for p in _on_disk() if p.split(".")[0] in tops}


def _on_disk() -> set[str]:
    """Packages under the top-level folders that are packages themselves (bilo, sim, models)."""
    found = set()
    for top in (d for d in ROOT.iterdir() if (d / "__init__.py").exists()):
        for init in top.glob("**/__init__.py"):
            found.add(".".join(init.parent.relative_to(ROOT).parts))
    return found


def test_every_package_on_disk_is_declared():
    mapped = {"models"}  # installed as sim.models (see [tool.setuptools.package-dir])
    assert _on_disk() - mapped <= _declared()


def test_entry_points_name_modules_that_exist():
    config = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    targets = [config["scripts"]["bilo"]]
    for group in config["entry-points"].values():
        targets.extend(group.values())
    for target in targets:
        module = target.split(":")[0]
        path = ROOT.joinpath(*module.split("."))
        assert path.with_suffix(".py").exists() or (path / "__init__.py").exists(), target
