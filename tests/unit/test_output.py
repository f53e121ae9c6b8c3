"""fsto.output: a file is replaced whole or not at all, and never replaced without leave."""

from __future__ import annotations

import errno
import os
import signal
import stat
import subprocess
import sys
import time
from pathlib import Path

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from fsto import OutputError, output


def leftovers(folder: Path) -> list[str]:
    return sorted(name for name in os.listdir(folder) if name.startswith("."))


@settings(max_examples=30, deadline=None)
@given(old=st.text(max_size=200), new=st.text(max_size=200))
def test_a_write_replaces_the_file_whole(tmp_path_factory: pytest.TempPathFactory, old: str, new: str) -> None:
    folder = tmp_path_factory.mktemp("out")
    path = folder / "result.json"
    output.write_text(path, old)
    output.write_text(path, new)
    assert path.read_bytes() == new.encode("utf-8") and leftovers(folder) == []


def test_without_overwrite_an_existing_file_stays(tmp_path: Path) -> None:
    path = tmp_path / "scenario.json"
    path.write_text("the user's own")
    with pytest.raises(OutputError, match="exists; choose another name"):
        output.write_text(path, "new", overwrite=False)
    assert path.read_text() == "the user's own" and leftovers(tmp_path) == []
    output.write_text(tmp_path / "fresh.json", "new", overwrite=False)
    assert (tmp_path / "fresh.json").read_text() == "new"


def test_a_failing_writer_leaves_the_earlier_file(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    path = tmp_path / "result.json"
    path.write_text("earlier")

    def half_then_full_disk(temporary: Path) -> None:
        temporary.write_text("half")
        raise OSError(errno.ENOSPC, "No space left on device")

    with pytest.raises(OutputError, match="No space left on device") as err:
        output.write_with(path, half_then_full_disk)
    assert err.value.path == str(path) and isinstance(err.value, OSError)
    # A failure when flushing to disk, after the whole text was written, too.
    monkeypatch.setattr(output, "_sync", lambda _: (_ for _ in ()).throw(OSError(errno.EIO, "Input/output error")))
    with pytest.raises(OutputError, match="Input/output error"):
        output.write_text(path, "new")
    assert path.read_text() == "earlier" and leftovers(tmp_path) == []


def test_targets_are_checked_before_any_work(tmp_path: Path) -> None:
    scenario = tmp_path / "scenario.json"
    scenario.write_text("{}")
    with pytest.raises(OutputError, match="is an input of this command"):
        output.check_target(tmp_path / "." / "scenario.json", overwrite=True, inputs=[scenario])
    with pytest.raises(OutputError, match="is a folder"):
        output.check_target(tmp_path, overwrite=True)
    with pytest.raises(OutputError, match="exists"):
        output.check_target(scenario, overwrite=False)
    with pytest.raises(OutputError, match="does not exist"):
        output.check_target(tmp_path / "missing" / "r.json", overwrite=True)
    assert output.check_target(scenario, overwrite=True) == scenario
    with pytest.raises(OutputError, match="not a folder"):
        output.makedirs(scenario)


# Rewrites one file over and over with texts of 1 MB, each one line of a single repeated letter.
WRITER = """
import sys
from fsto import output
letter = 0
while True:
    output.write_text(sys.argv[1], "abcdefgh"[letter % 8] * 1_000_000 + "\\n")
    letter += 1
"""


@pytest.mark.skipif(sys.platform == "win32", reason="SIGKILL")
def test_a_kill_mid_write_leaves_a_whole_file(tmp_path: Path) -> None:
    path = tmp_path / "result.json"
    output.write_text(path, "a" * 1_000_000 + "\n")
    for delay in (0.3, 0.45, 0.6, 0.75, 0.9):
        writer = subprocess.Popen([sys.executable, "-c", WRITER, str(path)])
        time.sleep(delay)
        writer.send_signal(signal.SIGKILL)
        writer.wait()
        text = path.read_text()
        assert len(text) == 1_000_001 and len(set(text[:-1])) == 1, delay
    # Only the temporary file of the write that was cut short may remain, never a broken target.
    assert all(name.startswith(".result.") and name.endswith(".json") for name in leftovers(tmp_path))


@pytest.mark.parametrize("umask", [0o022, 0o077, 0o002])
def test_a_new_file_gets_the_umask_permissions_and_a_replaced_file_keeps_its_own(tmp_path: Path, umask: int) -> None:
    previous = os.umask(umask)
    try:
        new = tmp_path / "new.json"
        output.write_text(new, "{}\n", overwrite=False)
        assert stat.S_IMODE(new.stat().st_mode) == 0o666 & ~umask
        kept = tmp_path / "kept.json"
        kept.write_text("old\n")
        kept.chmod(0o640)
        output.write_text(kept, "new\n")
        assert stat.S_IMODE(kept.stat().st_mode) == 0o640 and kept.read_text() == "new\n"
    finally:
        os.umask(previous)
