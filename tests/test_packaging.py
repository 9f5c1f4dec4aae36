"""The wheel ships every package: `pip install .` must work, not only `pip install -e .`."""

import shutil
import subprocess
import sys
import tomllib
import zipfile
from pathlib import Path

import pytest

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


@pytest.mark.slow
def test_the_wheel_holds_the_code_the_models_and_the_shipped_data(tmp_path: Path) -> None:
    """Build the wheel from a copy of the sources (an in-tree build reuses `build/`, whose stale
    files could hide a missing one) and look inside."""
    source = tmp_path / "source"
    source.mkdir()
    for name in ("pyproject.toml", "README.md"):
        shutil.copy(ROOT / name, source / name)
    skip = shutil.ignore_patterns("__pycache__")
    for folder in ("bilo", "sim", "models"):
        shutil.copytree(ROOT / folder, source / folder, ignore=skip)
    command = [sys.executable, "-m", "pip", "wheel", str(source), "--no-deps", "-q", "-w"]
    subprocess.run([*command, str(tmp_path / "wheel")], check=True, capture_output=True)
    (wheel,) = (tmp_path / "wheel").glob("*.whl")
    names = set(zipfile.ZipFile(wheel).namelist())
    for folder in ("bilo", "sim"):
        code = {p.relative_to(ROOT).as_posix() for p in (ROOT / folder).glob("**/*.py")}
        assert code <= names, sorted(code - names)
    assert {"sim/models/walker.xml", "bilo/py.typed"} <= names
    shipped = {f"sim/landscapes/{p.name}" for p in (ROOT / "sim" / "landscapes").glob("*.json")}
    assert len(shipped) > 100
    assert shipped == {n for n in names if n.startswith("sim/landscapes/")}
    calibrations = {
        f"sim/calibrations/{p.name}" for p in (ROOT / "sim" / "calibrations").glob("*.json")
    }
    assert len(calibrations) == 16
    assert calibrations == {n for n in names if n.startswith("sim/calibrations/")}
