"""The caches' keys: a source enters as its code, its comments and docstrings left out."""

import ast
import hashlib
import io
import tokenize
from importlib import resources

import pytest

from sim import calibration, provenance
from sim.provenance import NOT_PHYSICS, code_text

# Tokens of layout and comment: not compared.
LAYOUT = {
    tokenize.COMMENT,
    tokenize.NL,
    tokenize.NEWLINE,
    tokenize.INDENT,
    tokenize.DEDENT,
    tokenize.ENDMARKER,
}

SOURCE = '''"""Module docstring."""
import os  # a comment

X = 1   # trailing
S = "# not a comment"  # but this is


class A:
    """Class docstring,
    on two lines."""

    def f(self):
        "implicitly " "concatenated"  # both go
        return f"{X}"
    f"kept: an f-string evaluates what it holds"
    """A bare string after the code goes too."""
'''

CODE = """import os
X = 1
S = "# not a comment"
class A:
    def f(self):
        return f"{X}"
    f"kept: an f-string evaluates what it holds"
"""


def test_code_text_drops_comments_docstrings_blank_lines_and_trailing_spaces() -> None:
    assert code_text(SOURCE) == CODE
    # A string that is part of a statement is code, wherever it stands.
    assert code_text('x = (\n    "a"\n    "b"\n)\n') == 'x = (\n    "a"\n    "b"\n)\n'
    assert code_text('print(\n"doc-like")\n') == 'print(\n"doc-like")\n'


def _physics_source() -> str:
    return (resources.files("sim") / "person.py").read_text()


def test_editing_a_physics_sources_text_leaves_its_code_and_editing_its_code_does_not() -> None:
    source = _physics_source()
    assert '"""' in source and "# " in source
    reworded = (
        source.replace("# ", "# Reworded: ", 5)
        .replace('"""The simulated person', '"""Reworded. The simulated person', 1)
        .replace('"""The leg\'s gait phase', '"""Reworded:\n\n    the leg\'s gait phase', 1)
    )
    assert reworded.count("Reworded") == 7
    assert code_text(reworded) == code_text(source)
    assert code_text(source.replace("MIN_STANCE = 0.25", "MIN_STANCE = 0.26")) != code_text(source)
    assert code_text(source.replace("MIN_STANCE = 0.25", "MIN_STANCE  =  0.25")) != code_text(
        source
    )


def _code_tokens(source: str, docstring_rows: set[int]) -> list[str]:
    return [
        t.string
        for t in tokenize.generate_tokens(io.StringIO(source).readline)
        if t.type not in LAYOUT and not (t.type == tokenize.STRING and t.start[0] in docstring_rows)
    ]


def _docstring_rows(source: str) -> set[int]:
    """The rows of every statement that is only a string: what the parser calls one."""
    rows: set[int] = set()
    for node in ast.walk(ast.parse(source)):
        if (
            isinstance(node, ast.Expr)
            and isinstance(node.value, ast.Constant)
            and isinstance(node.value.value, (str, bytes))
        ):
            rows.update(range(node.lineno, (node.end_lineno or node.lineno) + 1))
    return rows


@pytest.mark.parametrize("package", ["sim", "bilo"])
def test_code_text_keeps_every_token_of_code_the_parser_sees(package: str) -> None:
    # The tokenizer's docstrings, checked against the parser's on every source of the project.
    for entry in resources.files(package).iterdir():
        if entry.name.endswith(".py"):
            source = entry.read_text()
            code = code_text(source)
            assert _code_tokens(code, set()) == _code_tokens(source, _docstring_rows(source))
            assert code_text(code) == code, entry.name


def test_the_physics_digest_reads_the_physics_sources_as_code(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    def digest() -> str:
        h = hashlib.sha256()
        provenance.physics_digest(h)
        return h.hexdigest()

    present, calibration_key = digest(), calibration.key()
    assert "person.py" not in NOT_PHYSICS
    real = provenance.code_text
    seen: list[str] = []

    def spy(source: str) -> str:
        seen.append(source)
        return real(source)

    monkeypatch.setattr(provenance, "code_text", spy)
    assert digest() == present
    assert _physics_source() in seen
    # The calibration's key reads its search as code too.
    monkeypatch.setattr(calibration, "code_text", spy)
    seen.clear()
    assert calibration.key() == calibration_key
    assert (resources.files("sim") / "calibrate.py").read_text() in seen
