"""Every notebook runs top to bottom (its code cells, in order, in a fresh interpreter)."""

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

NOTEBOOKS = sorted((Path(__file__).parents[1] / "notebooks").glob("*.ipynb"))


def _script(path: Path) -> str:
    cells = json.loads(path.read_text())["cells"]
    code = ["".join(c["source"]) for c in cells if c["cell_type"] == "code"]
    # A notebook's display calls need no screen here: show nothing.
    prelude = "import IPython.display as _d\n_d.display = lambda *a, **k: None\n"
    return prelude + "\n\n".join(code)


def test_there_are_notebooks():
    assert {p.name for p in NOTEBOOKS} >= {
        "quickstart.ipynb",
        "validation_study.ipynb",
        "tuning.ipynb",
    }


@pytest.mark.parametrize("path", NOTEBOOKS, ids=lambda p: p.stem)
def test_notebook_runs(path, tmp_path):
    env = {
        **os.environ,
        "BILO_NOTEBOOK_SUBJECTS": "3",
        "BILO_NOTEBOOK_MINUTES": "10",
        # The physics-free stand-in for the same subjects: the notebooks' sim default costs an
        # SSCM day of physics per subject, which tests/simulation covers.
        "BILO_NOTEBOOK_BACKEND": "surrogate",
        "MPLBACKEND": "Agg",
        "TMPDIR": str(tmp_path),
    }
    proc = subprocess.run(
        [sys.executable, "-c", _script(path)],
        capture_output=True,
        text=True,
        env=env,
        cwd=tmp_path,
        timeout=300,
    )
    assert proc.returncode == 0, proc.stderr[-3000:]
