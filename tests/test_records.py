"""`bilo.records.collect`: a study's rows kept on disk as they come."""

import json
from pathlib import Path

import pytest

from bilo import records


def test_collect_writes_each_row_before_the_next_is_made(tmp_path: Path) -> None:
    path = tmp_path / "rows.jsonl"
    path.write_text('{"stale": true}\n')

    def rows():
        for k in range(3):
            # What is on disk when row k is made: rows 0..k-1 only (the stale file is gone).
            on_disk = [json.loads(line) for line in path.read_text().splitlines()]
            assert on_disk == [{"k": j} for j in range(k)]
            yield {"k": k}

    kept = records.collect(rows(), path)
    assert kept == [{"k": 0}, {"k": 1}, {"k": 2}]
    assert list(records.read_records(path)) == kept


def test_collect_without_a_path_only_collects(tmp_path: Path) -> None:
    assert records.collect(iter([{"a": 1}]), None) == [{"a": 1}]
    assert list(tmp_path.iterdir()) == []


def test_appending_after_a_crash_drops_the_cut_line(tmp_path):
    # A crash between two writes of one line leaves it without its newline; a resumed run's
    # writer must not join the next line onto it.
    path = tmp_path / "breaths.jsonl"
    path.write_text('{"k": 1}\n{"k": 2, "y": 0.5')
    with records.RecordWriter(path) as writer:
        writer.append({"k": 2})
    assert list(records.read_records(path)) == [{"k": 1}, {"k": 2}]
    assert path.read_text() == '{"k": 1}\n{"k": 2}\n'


@pytest.mark.parametrize(
    ("kept", "cut"),
    [
        ("", '{"k": 1'),  # the file's only line was cut
        ('{"k": 1}\n', '{"y": "' + "x" * 10_000),  # a cut line longer than the tail chunk
        ('{"k": 1}\n' * 3000, '{"k"'),  # a long file: only its tail is read
        ("", ""),  # an empty file
        ('{"k": 1}\n', ""),  # nothing cut
    ],
)
def test_the_cut_line_alone_is_dropped(tmp_path, kept, cut):
    path = tmp_path / "breaths.jsonl"
    path.write_text(kept + cut)
    records.RecordWriter(path).close()
    assert path.read_text() == kept


def test_write_json_replaces_the_file_whole_and_leaves_no_temporary_behind(tmp_path: Path) -> None:
    path = tmp_path / "summary.json"
    # Another writer's temporary (under the old fixed name): neither read nor removed.
    other = tmp_path / "summary.json.tmp"
    other.write_text("half a fil")
    records.write_json(path, {"a": 1})
    records.write_json(path, {"b": [1.5, 2]})
    assert json.loads(path.read_text()) == {"b": [1.5, 2]}
    assert sorted(p.name for p in tmp_path.iterdir()) == ["summary.json", "summary.json.tmp"]
    assert other.read_text() == "half a fil"
    # The permissions of any file written here, not a temporary file's private ones.
    plain = tmp_path / "plain"
    plain.write_text("")
    assert path.stat().st_mode == plain.stat().st_mode


def test_write_json_that_fails_leaves_the_old_file_and_no_temporary(tmp_path: Path) -> None:
    path = tmp_path / "summary.json"
    records.write_json(path, {"a": 1})
    with pytest.raises(ValueError):
        records.write_json(path, {"a": float("nan")})
    assert json.loads(path.read_text()) == {"a": 1}
    assert [p.name for p in tmp_path.iterdir()] == ["summary.json"]
