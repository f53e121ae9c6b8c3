"""fsto bench: per-case records, resuming, both executors, the table."""

from __future__ import annotations

import io
import json
import os
import signal
import subprocess
import sys
import time
from collections.abc import Iterator
from concurrent.futures.process import BrokenProcessPool
from dataclasses import replace
from pathlib import Path

import pytest

from fsto import bench
from fsto.cli import main
from fsto.progress import Progress
from fsto.scenarios import any_direction_case, warehouse_case

PLAN = bench.BenchPlan(cases=3, obstacles=(1, 6), seed=5)


@pytest.fixture(scope="module")
def process_records(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, list[dict[str, object]]]:
    results = tmp_path_factory.mktemp("bench") / "runs.jsonl"
    return results, bench.run(PLAN, results, workers=2)


def test_records_one_line_per_case(process_records: tuple[Path, list[dict[str, object]]]) -> None:
    results, records = process_records
    lines = results.read_text().splitlines()
    assert len(lines) == len(records) == 6
    assert {(r["n_obs"], r["seed"]) for r in map(json.loads, lines)} == set(PLAN.case_keys())
    record = records[0]
    assert (record["n_obs"], record["seed"]) == (1, 5)
    for method in bench.METHODS:
        part = record[method]
        assert isinstance(part, dict)
        assert {
            "status",
            "verified",
            "node_feasible",
            "cpu_s",
            "wall_s",
            "stage1",
            "stage2",
            "min_clearance",
            "certified_clearance",
        } <= set(part)
        assert part["cpu_s"] > 0 and part["stage2"]["iterations"] > 0
    assert record["straight"]["stage1"]["status"] == "skipped"


def test_resume_runs_only_what_is_missing(process_records: tuple[Path, list[dict[str, object]]], tmp_path: Path) -> None:
    results, records = process_records
    copy = tmp_path / "runs.jsonl"
    lines = results.read_text().splitlines(keepends=True)
    # An interruption mid-write leaves half a line: it is dropped and that case runs again.
    copy.write_text("".join(lines[:4]) + lines[4][: len(lines[4]) // 2])
    again = bench.run(PLAN, copy, workers=1)
    assert len(copy.read_text().splitlines()) == 6
    assert [bench.deterministic_part(r) for r in again] == [bench.deterministic_part(r) for r in records]
    before = copy.read_text()
    assert bench.run(PLAN, copy, workers=1) == again and copy.read_text() == before
    for bad in ("not json", "{}", "[]", '{"n_obs": 1, "seed": "5", "fsto": {}}'):
        copy.write_text(bad + "\n" + before)
        with pytest.raises(bench.BenchError, match="line 1"):
            bench.run(PLAN, copy, workers=1)
        with pytest.raises(bench.BenchError, match="line 1"):
            bench.read_results(copy)
        assert copy.read_text() == bad + "\n" + before  # a file in doubt is left as it is


def test_a_second_bench_on_one_file_is_refused(process_records: tuple[Path, list[dict[str, object]]], tmp_path: Path) -> None:
    fcntl = pytest.importorskip("fcntl")
    copy = tmp_path / "runs.jsonl"
    copy.write_bytes(process_records[0].read_bytes())
    with open(copy, "ab") as other:
        fcntl.flock(other.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
        with pytest.raises(bench.BenchError, match="being written by another fsto bench"):
            bench.run(PLAN, copy, workers=1)
    assert copy.read_bytes() == process_records[0].read_bytes()


def test_a_dead_workers_cases_run_again_in_a_new_pool(
    process_records: tuple[Path, list[dict[str, object]]], tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    real = bench._process_records
    pools: list[int] = []

    def dies_after_two(*args: object) -> Iterator[dict[str, object]]:
        pools.append(len(args[0]))  # type: ignore[arg-type]
        records = real(*args)  # type: ignore[arg-type]
        yield next(records)
        yield next(records)
        raise BrokenProcessPool("a process in the pool was terminated abruptly")

    # Every pool dies after two records: three pools, then the run stops with what it has.
    monkeypatch.setattr(bench, "_process_records", dies_after_two)
    results = tmp_path / "runs.jsonl"
    with pytest.raises(bench.BenchError, match=r"died .* in 3 pools in a row, after 6 new records; every record so far is kept"):
        bench.run(replace(PLAN, cases=5), results, workers=1)
    assert pools == [10, 8, 6] and len(bench.read_results(results)) == 6
    # One pool dies: the next runs the cases left, and the records are those of an unbroken run.
    calls = iter([dies_after_two, real])
    monkeypatch.setattr(bench, "_process_records", lambda *args: next(calls)(*args))
    again = tmp_path / "again.jsonl"
    records = bench.run(PLAN, again, workers=1)
    assert [bench.deterministic_part(r) for r in records] == [bench.deterministic_part(r) for r in process_records[1]]
    assert len(again.read_text().splitlines()) == 6


WORKERS_OF = """
import os, sys, time
from pathlib import Path
bench = int(sys.argv[1])
def children(pid):
    try:
        return [int(c) for t in os.listdir(f"/proc/{pid}/task") for c in Path(f"/proc/{pid}/task/{t}/children").read_text().split()]
    except OSError:
        return []
print(" ".join(map(str, children(bench))))
"""


@pytest.mark.slow
@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc")
def test_workers_end_when_the_bench_is_killed(tmp_path: Path) -> None:
    command = [sys.executable, "-m", "fsto", "bench", "--cases", "200", "--obstacles", "10", "--workers", "2"]
    run = subprocess.Popen([*command, "--results", str(tmp_path / "r.jsonl")], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    workers: list[int] = []
    for _ in range(120):  # the pool starts within seconds
        time.sleep(0.25)
        listed = subprocess.run([sys.executable, "-c", WORKERS_OF, str(run.pid)], capture_output=True, text=True).stdout.split()
        workers = [int(pid) for pid in listed]
        if len(workers) >= 2:
            break
    assert len(workers) >= 2, "the bench started no workers"
    run.send_signal(signal.SIGKILL)
    run.wait()
    deadline = time.monotonic() + 20
    while any(Path(f"/proc/{pid}").exists() and "zombie" not in _state(pid) for pid in workers) and time.monotonic() < deadline:
        time.sleep(0.2)
    assert [pid for pid in workers if Path(f"/proc/{pid}").exists() and "zombie" not in _state(pid)] == []


def _state(pid: int) -> str:
    try:
        return next(line for line in Path(f"/proc/{pid}/status").read_text().splitlines() if line.startswith("State:")).lower()
    except (OSError, StopIteration):
        return "zombie"


def test_dask_local_cluster_gives_the_same_cases(process_records: tuple[Path, list[dict[str, object]]], tmp_path: Path) -> None:
    pytest.importorskip("distributed")
    _, records = process_records
    before = dict(os.environ)
    on_dask = bench.run(PLAN, tmp_path / "dask.jsonl", workers=2, executor="dask")
    assert [bench.deterministic_part(r) for r in on_dask] == [bench.deterministic_part(r) for r in records]
    # The local cluster's nannies leave the bench's environment (glibc's trim threshold) as it was.
    assert dict(os.environ) == before


def test_the_paper_pipeline_runs_apart(tmp_path: Path) -> None:
    results = tmp_path / "paper.jsonl"
    paper = bench.BenchPlan(cases=1, obstacles=(3,), seed=0, pipeline=bench.Pipeline("paper"))
    (record,) = bench.run(paper, results, workers=1)
    assert record["pipeline"] == "paper" and record["fsto"]["stage1"]["status"] == "found"
    with pytest.raises(bench.BenchError, match="paper"):
        bench.run(bench.BenchPlan(cases=1, obstacles=(3,), seed=0), results, workers=1)


def synthetic(n_obs: int, seed: int, found: bool, verified: bool, node: bool, straight: bool, cost: float = 1.0) -> dict[str, object]:
    def method(stage1: str, ok: bool, node_ok: bool, cpu: float) -> dict[str, object]:
        # The whole plan took 2 ms more than its stages: a retry whose Stage 2 the report drops.
        return {
            "verified": ok,
            "node_feasible": node_ok,
            "cpu_s": cpu + 0.003,
            "wall_s": cpu + 0.003,
            "stage1": {"status": stage1, "cpu_s": 0.001, "wall_s": 0.001},
            "stage2": {"status": "converged", "cpu_s": cpu, "wall_s": cpu, "cost": cost},
            "final_distance": cost**0.5,
        }

    return {
        "n_obs": n_obs,
        "seed": seed,
        "pipeline": "fsto",
        "fsto": method("found" if found else "no_path", verified, node, 0.010),
        "straight": method("skipped", straight, straight, 0.030),
    }


def test_table_counts_success_both_ways_beside_the_paper() -> None:
    records = [
        synthetic(3, 0, True, True, True, True),
        synthetic(3, 1, True, False, True, False),
        synthetic(3, 2, True, True, True, False),
        synthetic(3, 3, False, False, False, True),
    ]
    records[0]["fsto"]["braking_clearance"] = -0.1  # type: ignore[index]
    row = bench.summarize(records)[3]
    assert row["stage1_success"] == 0.75
    assert row["stage2_verified"] == pytest.approx(2 / 3) and row["stage2_node"] == 1.0
    assert row["straight_verified"] == 0.5
    assert row["ratio"] == pytest.approx((0.001 + 0.010) / 0.030)
    text = bench.render({3: row}, "test machine")
    assert "| 3 | 4 | 75.0 % / 99.3 % | 1.0 / 35 |" in text
    assert "66.7 % / 100.0 %" in text and "| 100.0 % | 66.7 % | 50.0 % | 50.0 % | 0.37 | 1.00 | 50.0 % |" in text
    # S2 wall median and p99 (the last Stage 2), then the whole plan's, then the competitor's.
    assert "| 3 | 1.0 | 10.0 | 30.0 | 10.0 | 10.0 | 13.0 | 13.0 | 30.0 |" in text
    # The verified plans end 1 m from the goal; none was judged against a tolerance.
    assert "| 50.0 % | 1.00 | - |" in text
    records[0]["fsto"]["reached_goal"], records[2]["fsto"]["reached_goal"] = True, False  # type: ignore[index]
    assert bench.summarize(records)[3]["reached_goal"] == 0.5
    # Another family's table has no paper figures beside fsto's.
    other = bench.render({3: row}, "test machine", family="any_direction")
    assert other.startswith("Table II's figures on the any_direction family") and "/ 99.3 %" not in other and "| 3 | 4 | 75.0 % |" in other


def test_a_family_with_a_goal_tolerance_runs_apart_and_records_arrival(tmp_path: Path) -> None:
    pipeline = bench.Pipeline(family="any_direction", goal_tolerance=2.0)
    assert pipeline.label == "fsto-anydirection-goal2"
    results = tmp_path / "any.jsonl"
    records = bench.run(bench.BenchPlan(cases=2, obstacles=(2,), seed=0, pipeline=pipeline), results, workers=1)
    scenario = any_direction_case(2, 0)
    assert [r["pipeline"] for r in records] == [pipeline.label] * 2
    first = records[0]["fsto"]
    assert first["verified"] and first["reached_goal"] == (first["final_distance"] <= 2.0)
    assert first["status"] == ("success" if first["reached_goal"] else "goal_not_reached")
    assert pipeline.case(2, 0) == scenario
    with pytest.raises(ValueError, match="family must be one of table2, any_direction, big_scene, warehouse"):
        bench.Pipeline(family="harbour")


def test_comparison_pairs_cases_and_counts_cost_on_those_both_solved() -> None:
    ours = [synthetic(2, seed, True, seed != 3, True, True, cost=cost) for seed, cost in enumerate([1.0, 4.0, 9.0, 0.0])]
    theirs = [synthetic(2, seed, True, seed != 0, True, True, cost=cost) for seed, cost in enumerate([0.0, 1.0, 16.0, 1.0, 5.0])]
    for record in theirs:
        record["pipeline"] = "paper"
    text = bench.compare(ours, theirs)
    # Cases 0-2 are verified here and node-feasible there: cost differences +1, +3 and -7, final
    # distances +1, +1 and -1.
    assert "| 2 | 4 | 75.0 % | 75.0 % | 100.0 % | 3 | +1.00 | -5.40 / +2.60 | 33.3 % | +1.00 | +1.00 |" in text, text
    assert text.startswith("fsto against paper")
    # Two runs of one pipeline are told apart by which run they are.
    assert bench.compare(ours, ours).startswith("this run against the other run")


def test_progress_line_and_cli(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    stream = io.StringIO()
    progress = Progress(stream=stream, force=True)
    progress(0, 3)
    progress(3, 3)
    assert "3/3 cases" in stream.getvalue() and stream.getvalue().endswith("\n")
    assert Progress(stream=io.StringIO()).enabled is False
    table = tmp_path / "table.md"
    code = main(
        ["bench", "--cases", "1", "--obstacles", "2", "--workers", "1", "--results", str(tmp_path / "r.jsonl"), "--table", str(table)]
    )
    assert code == 0 and "| 2 | 1 |" in table.read_text() and "Table II reproduced" in capsys.readouterr().out
    variant = tmp_path / "variant.jsonl"
    code = main(
        [
            "bench",
            "--cases",
            "1",
            "--obstacles",
            "2",
            "--workers",
            "1",
            "--results",
            str(variant),
            "--discs",
            "2",
            "--terminal-safety",
            "4",
            "--against",
            str(tmp_path / "r.jsonl"),
        ]
    )
    out = capsys.readouterr().out
    assert code == 0 and "fsto-discs2-terminal4 pipeline" in out and "fsto-discs2-terminal4 against fsto" in out
    (record,) = bench.read_results(variant)
    assert record["pipeline"] == "fsto-discs2-terminal4" and record["fsto"]["verified"]
    # Every record carries how its plan fares braking after t_f.
    assert record["fsto"]["braking_clearance"] is not None
    with pytest.raises(SystemExit) as usage:
        main(["bench", "--obstacles", "x-y"])
    assert usage.value.code == 2 and "expected counts like 1-10" in capsys.readouterr().err


@pytest.mark.slow
def test_kills_at_any_moment_lose_no_record(tmp_path: Path) -> None:
    results = tmp_path / "runs.jsonl"
    command = [sys.executable, "-m", "fsto", "bench", "--cases", "40", "--obstacles", "1", "--workers", "1", "--results", str(results)]
    counts = []
    for delay in (2.0, 3.0, 4.0, 5.0):
        run = subprocess.Popen(command, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        time.sleep(delay)
        run.send_signal(signal.SIGKILL)
        run.wait()
        # Every complete line is a record; only the last may be cut short.
        records = bench.read_results(results) if results.exists() else []
        counts.append(len(records))
    assert counts == sorted(counts), "a kill lost records"
    assert subprocess.run(command, capture_output=True).returncode == 0
    records = bench.read_results(results)
    assert sorted((r["n_obs"], r["seed"]) for r in records) == [(1, seed) for seed in range(40)]
    assert results.read_bytes().endswith(b"\n") and len(results.read_bytes().splitlines()) == 40


def test_the_warehouse_family_plans_its_own_vehicle_among_shelves(tmp_path: Path) -> None:
    pipeline = bench.Pipeline(family="warehouse")
    assert pipeline.label == "fsto-warehouse" and pipeline.case(3, 2) == warehouse_case(3, 2)
    assert pipeline.case(3, 2).vehicle.discs == 3 and bench.Pipeline(family="warehouse", discs=2).case(3, 2).vehicle.discs == 2
    records = bench.run(bench.BenchPlan(cases=2, obstacles=(3,), seed=0, pipeline=pipeline), tmp_path / "w.jsonl", workers=1)
    assert [r["pipeline"] for r in records] == ["fsto-warehouse"] * 2 and all(r["fsto"]["verified"] for r in records)
