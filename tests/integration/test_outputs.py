"""What the commands write: never over their inputs, never over existing files without --force,
checked before planning, and a result that cannot be written is kept."""

from __future__ import annotations

import errno
import json
import shutil
import subprocess
import sys
from collections.abc import Callable, Iterator
from pathlib import Path

import pytest
from PIL import Image

from fsto import PlanResult, output
from fsto.cli import EXIT_INTERRUPTED, EXIT_OUTPUT, main


def test_plan_never_writes_over_its_input(scenario_file: Path, capsys: pytest.CaptureFixture[str]) -> None:
    before = scenario_file.read_bytes()
    for force in ([], ["--force"]):
        assert main(["plan", str(scenario_file), "--result", str(scenario_file), *force]) == EXIT_OUTPUT
        captured = capsys.readouterr()
        assert "is an input of this command" in captured.err and "status:" not in captured.out  # refused before planning
    assert scenario_file.read_bytes() == before


def test_existing_outputs_stay_unless_forced(scenario_file: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    result = tmp_path / "result.json"
    result.write_text("the user's own")
    assert main(["plan", str(scenario_file), "--result", str(result)]) == EXIT_OUTPUT
    assert "exists" in capsys.readouterr().err and result.read_text() == "the user's own"
    assert main(["plan", str(scenario_file), "--result", str(result), "--force"]) == 0
    assert PlanResult.load(result).success


def test_demo_keeps_the_users_files_in_its_folder(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    (tmp_path / "scenario.json").write_text("mine")
    assert main(["demo", "--output", str(tmp_path)]) == EXIT_OUTPUT
    assert (tmp_path / "scenario.json").read_text() == "mine" and not (tmp_path / "result.json").exists()
    assert "scenario.json" in capsys.readouterr().err


@pytest.mark.parametrize(
    "command, needle",
    [
        (["plan", "{scenario}", "--output", "{tmp}/result.json"], "--output is a folder in every command; for one file use --result"),
        (["show", "{scenario}", "--output", "{tmp}/picture.png"], "for one file use --image"),
        (["plan", "{scenario}", "--result", "{tmp}"], "is a folder; give a file name"),
        (["plan", "{scenario}", "--plot", "{tmp}/missing/plan.png"], "does not exist"),
        (["plan", "{scenario}", "--result", "{tmp}/same", "--plot", "{tmp}/same"], "is named twice in this command"),
        (["plan", "{scenario}", "--output", "{tmp}/out", "--plot", "{tmp}/out/plan.png"], "is named twice in this command"),
        (["simulate", "{scenario}", "--output", "{scenario}"], "--output is a folder in every command; give a folder name"),
        (["simulate", "{scenario}", "--output", "{tmp}/notes"], "exists and is not a folder"),
    ],
)
def test_bad_outputs_are_refused_before_planning(
    scenario_file: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str], command: list[str], needle: str
) -> None:
    (tmp_path / "notes").write_text("a file")
    argv = [part.format(scenario=scenario_file, tmp=tmp_path) for part in command]
    assert main(argv) == EXIT_OUTPUT
    captured = capsys.readouterr()
    assert needle in captured.err and "status:" not in captured.out and "cycles" not in captured.out


def test_a_result_that_cannot_be_written_is_kept(
    scenario_file: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    result = tmp_path / "result.json"
    result.write_text("earlier")
    # The disk fills while the result is flushed.
    monkeypatch.setattr(output, "_sync", lambda _: (_ for _ in ()).throw(OSError(errno.ENOSPC, "No space left on device")))
    assert main(["plan", str(scenario_file), "--result", str(result), "--force"]) == EXIT_OUTPUT
    err = capsys.readouterr().err
    assert "No space left on device; the result is kept in " in err and result.read_text() == "earlier"
    kept = Path(err.rsplit("kept in ", 1)[1].strip())
    try:
        assert PlanResult.load(kept).success
    finally:
        kept.unlink()


def test_output_folders_hold_each_commands_files(scenario_file: Path, tmp_path: Path) -> None:
    assert main(["plan", str(scenario_file), "--output", str(tmp_path / "plan")]) == 0
    assert PlanResult.load(tmp_path / "plan" / "result.json").success and (tmp_path / "plan" / "plan.png").exists()
    # Every figure of a plan's result; an animation with --animate.
    assert main(["show", str(scenario_file), str(tmp_path / "plan" / "result.json"), "--output", str(tmp_path / "show")]) == 0
    assert sorted(p.name for p in (tmp_path / "show").iterdir()) == ["obstacles.png", "occupancy.png", "plan.png", "profiles.png"]
    # A second run into the same folder refuses, then replaces with --force.
    assert main(["show", str(scenario_file), "--output", str(tmp_path / "show"), "--animate"]) == EXIT_OUTPUT
    assert main(["show", str(scenario_file), "--output", str(tmp_path / "show"), "--animate", "--force"]) == 0
    assert (tmp_path / "show" / "animation.gif").exists()
    # plan --plot FILE.gif animates the plan.
    assert main(["plan", str(scenario_file), "--plot", str(tmp_path / "plan.gif")]) == 0
    with Image.open(tmp_path / "plan.gif") as gif:
        assert gif.n_frames == 61


def test_ctrl_c_is_a_short_message(scenario_file: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]) -> None:
    def interrupted(*args: object, **kwargs: object) -> None:
        raise KeyboardInterrupt

    monkeypatch.setattr("fsto.cli.Planner.plan", interrupted)
    assert main(["plan", str(scenario_file)]) == EXIT_INTERRUPTED
    assert capsys.readouterr().err.strip() == "fsto: interrupted"


def test_bench_table_never_replaces_its_records(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    records = tmp_path / "records.jsonl"
    records.write_text(json.dumps({"n_obs": 1, "seed": 0, "fsto": {}}) + "\n")
    before = records.read_bytes()
    assert main(["bench", "--cases", "1", "--obstacles", "1", "--results", str(records), "--table", str(records), "--force"]) == EXIT_OUTPUT
    assert "is an input of this command" in capsys.readouterr().err and records.read_bytes() == before


@pytest.fixture
def small_filesystem(tmp_path: Path) -> Iterator[Callable[[str], Path]]:
    """Mounts tmpfs folders of given options (Linux, as root; skips elsewhere) and unmounts them."""
    mounted: list[Path] = []

    def mount(options: str) -> Path:
        folder = tmp_path / f"fs{len(mounted)}"
        folder.mkdir()
        run = subprocess.run(["mount", "-t", "tmpfs", "-o", options, "tmpfs", str(folder)], capture_output=True, text=True)
        if run.returncode != 0:
            pytest.skip(f"cannot mount a tmpfs here: {run.stderr.strip()}")
        mounted.append(folder)
        return folder

    yield mount
    for folder in mounted:
        subprocess.run(["umount", str(folder)], check=False)


@pytest.mark.skipif(not sys.platform.startswith("linux") or shutil.which("mount") is None, reason="tmpfs")
def test_a_full_filesystem_loses_nothing(
    scenario_file: Path, small_filesystem: Callable[[str], Path], capsys: pytest.CaptureFixture[str]
) -> None:
    full = small_filesystem("size=16k")
    earlier = full / "result.json"
    earlier.write_text('{"an": "earlier result"}\n')
    # The result (about 17 KB) does not fit in the 12 KB left.
    assert main(["plan", str(scenario_file), "--result", str(earlier), "--force"]) == EXIT_OUTPUT
    err = capsys.readouterr().err
    assert "No space left on device; the result is kept in " in err, err
    assert earlier.read_text() == '{"an": "earlier result"}\n' and sorted(p.name for p in full.iterdir()) == ["result.json"]
    kept = Path(err.rsplit("kept in ", 1)[1].strip())
    try:
        assert PlanResult.load(kept).success
    finally:
        kept.unlink()


@pytest.mark.skipif(not sys.platform.startswith("linux") or shutil.which("mount") is None, reason="tmpfs")
def test_a_read_only_folder_is_refused_before_planning(
    scenario_file: Path, small_filesystem: Callable[[str], Path], capsys: pytest.CaptureFixture[str]
) -> None:
    read_only = small_filesystem("size=1m,ro")
    assert main(["plan", str(scenario_file), "--result", str(read_only / "result.json")]) == EXIT_OUTPUT
    captured = capsys.readouterr()
    assert "status:" not in captured.out and "result.json" in captured.err, captured.err
