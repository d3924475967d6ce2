"""The results file keeps what it holds: a cut last line is never joined by the next run's
header, a run without episodes leaves the file as it was, and a bad path is one line."""

from __future__ import annotations

import json
import logging
from pathlib import Path

import pytest

from sim_server.results import ResultsError, ResultsWriter, read_episodes_with_runs


def _lines(path) -> list[str]:
    return path.read_text(encoding="utf-8").splitlines()


def test_append_after_a_cut_line_starts_on_a_line_of_its_own(tmp_path) -> None:
    path = tmp_path / "r.jsonl"
    w = ResultsWriter(path, {"team": "a"})
    w.write({"type": "episode", "seed": 1})
    w.close()
    with open(path, "a", encoding="utf-8") as f:
        f.write('{"type": "episode", "se')  # a writer killed mid-line
    w = ResultsWriter(path, {"team": "b"})
    w.write({"type": "episode", "seed": 2})
    w.close()
    lines = _lines(path)
    assert lines[2] == '{"type": "episode", "se'  # still broken, alone on its line
    header = json.loads(lines[3])
    assert header["team"] == "b" and header["after_truncated_line"] is True
    # Each episode is read with its own run's header: the new team is never lost.
    assert [(run["team"], ep["seed"]) for run, ep in read_episodes_with_runs(path)] == [
        ("a", 1),
        ("b", 2),
    ]


def test_a_run_without_episodes_leaves_nothing_behind(tmp_path) -> None:
    fresh = tmp_path / "new" / "r.jsonl"
    ResultsWriter(fresh, {"team": "a"}).close()
    assert not fresh.exists()
    kept = tmp_path / "kept.jsonl"
    w = ResultsWriter(kept, {"team": "a"})
    w.write({"type": "episode", "seed": 1})
    w.close()
    before = kept.read_bytes()
    ResultsWriter(kept, {"team": "b"}).close()  # appended a header, then took it back
    assert kept.read_bytes() == before


@pytest.mark.parametrize("case", ["directory", "under_a_file", "read_only"])
def test_a_path_that_cannot_be_written_is_one_line(tmp_path, case) -> None:
    if case == "directory":
        path = tmp_path
    elif case == "under_a_file":
        (tmp_path / "file").write_text("x")
        path = tmp_path / "file" / "r.jsonl"
    else:  # a folder nobody may write to, root included (sysfs)
        path = Path("/sys/fs/r.jsonl")
    with pytest.raises(ResultsError) as info:
        ResultsWriter(path, {"team": "a"})
    text = str(info.value)
    assert "\n" not in text and str(path) in text and text.startswith("cannot write results")


def test_a_broken_line_inside_the_file_is_said_not_hidden(tmp_path, caplog) -> None:
    path = tmp_path / "r.jsonl"
    path.write_text('{"type": "run"}\nnot json\n{"type": "episode", "seed": 3}\n')
    with caplog.at_level(logging.WARNING, logger="sim_server.results"):
        pairs = read_episodes_with_runs(path)
    assert [ep["seed"] for _, ep in pairs] == [3]
    assert "line(s) [2] are not JSON" in caplog.text


_FULL_DISK = """
import resource, signal, sys
from sim_server.results import ResultsError, ResultsWriter
signal.signal(signal.SIGXFSZ, signal.SIG_IGN)  # a write past the limit fails (EFBIG) instead
size = int(sys.argv[2])
resource.setrlimit(resource.RLIMIT_FSIZE, (size + 40, size + 40))  # room for part of a header
try:
    ResultsWriter(sys.argv[1], {"team": "b"})
except ResultsError as exc:
    print(exc)
"""


def test_a_header_that_cannot_be_written_whole_is_taken_back(tmp_path) -> None:
    """A disk that fills in the middle of the header (here a file-size limit, as a full disk
    does): the file is left byte for byte as it was, and the failure is one line."""
    import subprocess
    import sys

    path = tmp_path / "r.jsonl"
    w = ResultsWriter(path, {"team": "a"})
    w.write({"type": "episode", "seed": 1})
    w.close()
    before = path.read_bytes()
    done = subprocess.run(
        [sys.executable, "-c", _FULL_DISK, str(path), str(len(before))],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert done.returncode == 0, done.stderr
    assert done.stdout.startswith("cannot write results to") and done.stdout.count("\n") == 1
    assert path.read_bytes() == before
