"""Table II of the paper, reproduced: FSTO and the straight-line competitor on the same seeded cases.

Each case is planned twice in a worker process, which builds its solvers once: by FSTO (Stage 1,
then Stage 2 warm-started from the rough path) and by the competitor (Stage 2 warm-started from
the straight line). One JSON line per case is appended to a results file as soon as it is done, so
an interrupted run resumes where it stopped. Times are CPU seconds of the planning thread (the
paper's measure) with wall seconds beside them.
"""

from __future__ import annotations

import ctypes
import importlib
import json
import math
import os
import signal
import sys
import threading
import time
from collections.abc import Callable, Iterable, Iterator
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass, replace
from multiprocessing import get_context
from pathlib import Path
from typing import Any, BinaryIO, Literal

import numpy as np

from fsto.discretization import SCHEMES, element_map
from fsto.errors import FstoError, shown
from fsto.model import FloatArray, Scenario, Vehicle
from fsto.planner import Planner, PlannerSettings
from fsto.result import PlanResult, Trajectory
from fsto.scenarios import FAMILIES
from fsto.verify import Tolerances, braking_clearance

METHODS = ("fsto", "straight")
# Table II of the paper: per N_obs, Stage 1 / Stage 2 / competitor as
# (success rate %, average, maximum, 99th percentile CPU s).
PAPER_TABLE2: dict[int, tuple[tuple[float, float, float, float], ...]] = {
    1: ((99.720, 0.033, 0.269, 0.041), (100.000, 0.140, 0.328, 0.173), (99.619, 0.215, 1.006, 0.398)),
    2: ((99.620, 0.033, 0.109, 0.042), (100.000, 0.143, 0.294, 0.183), (98.510, 0.228, 1.106, 0.423)),
    3: ((99.280, 0.035, 0.053, 0.043), (99.980, 0.148, 0.779, 0.191), (97.138, 0.226, 2.029, 0.450)),
    4: ((98.960, 0.038, 0.084, 0.051), (100.000, 0.160, 0.334, 0.243), (95.154, 0.236, 1.465, 0.466)),
    5: ((98.300, 0.039, 0.074, 0.049), (100.000, 0.158, 0.408, 0.223), (92.231, 0.243, 1.136, 0.555)),
    6: ((97.980, 0.040, 0.077, 0.050), (100.000, 0.163, 0.454, 0.237), (89.465, 0.249, 1.784, 0.513)),
    7: ((97.680, 0.043, 0.105, 0.067), (99.959, 0.179, 0.667, 0.287), (85.075, 0.254, 2.448, 0.564)),
    8: ((97.140, 0.045, 0.090, 0.060), (100.000, 0.180, 0.820, 0.278), (81.967, 0.258, 2.006, 0.604)),
    9: ((96.980, 0.046, 0.159, 0.061), (100.000, 0.186, 1.973, 0.321), (79.210, 0.267, 1.436, 0.643)),
    10: ((96.840, 0.048, 0.100, 0.069), (99.979, 0.194, 0.918, 0.329), (75.067, 0.271, 2.877, 0.674)),
}
# Node-only feasibility tolerates what the solver's own tolerance leaves.
NODE_TOLERANCE = 1e-6


class BenchError(FstoError):
    """The benchmark cannot run as asked (a missing optional dependency, a damaged results file)."""


# --- one case, in a worker -------------------------------------------------------------------


@dataclass(frozen=True)
class Pipeline:
    """What a run plans with: fsto's settings or the paper's formulation
    (``PlannerSettings.paper``), on the cases of a ``family`` (:data:`fsto.scenarios.FAMILIES`:
    Table II's, goals in any direction, the big scene, the warehouse) with a footprint of ``discs``
    discs (:class:`fsto.Vehicle`; None: the family's own vehicle, Table I's covering circle but in
    the warehouse), ``terminal_safety`` seconds of terminal safety, obstacles that take
    ``motion_scale`` horizons to travel their curves, and ``goal_tolerance``
    (``PlannerSettings.goal_tolerance``: with it the records say which plans reached the goal)."""

    formulation: Literal["fsto", "paper"] = "fsto"
    discs: int | None = None
    terminal_safety: float = 0.0
    motion_scale: float = 1.0
    family: str = "table2"
    goal_tolerance: float | None = None

    def __post_init__(self) -> None:
        # Checked here, before any worker starts, by the objects that own the rules.
        if self.discs is not None:
            Vehicle(discs=self.discs)
        self.settings("search")
        if not (math.isfinite(self.motion_scale) and self.motion_scale > 0):
            raise ValueError(f"motion_scale must be a finite number > 0, got {shown(self.motion_scale)}")
        if self.family not in FAMILIES:
            raise ValueError(f"family must be one of {', '.join(FAMILIES)}, got {shown(self.family)}")

    @property
    def label(self) -> str:
        """The name records carry, e.g. ``fsto``, ``paper``, ``fsto-discs2-terminal5``."""
        parts: list[str] = [self.formulation]
        if self.discs not in (None, 1):
            parts.append(f"discs{self.discs}")
        if self.terminal_safety:
            parts.append(f"terminal{self.terminal_safety:g}")
        if self.motion_scale != 1.0:
            parts.append(f"motion{self.motion_scale:g}")
        if self.family != "table2":
            parts.append(self.family.replace("_", ""))
        if self.goal_tolerance is not None:
            parts.append(f"goal{self.goal_tolerance:g}")
        return "-".join(parts)

    def settings(self, init: Literal["search", "straight"]) -> PlannerSettings:
        base = PlannerSettings.paper(init) if self.formulation == "paper" else PlannerSettings(init=init)
        return replace(base, ocp=replace(base.ocp, terminal_safety=self.terminal_safety), goal_tolerance=self.goal_tolerance)

    def case(self, n_obstacles: int, seed: int) -> Scenario:
        return FAMILIES[self.family](n_obstacles, seed, None if self.discs is None else Vehicle(discs=self.discs), self.motion_scale)


FSTO = Pipeline()
_PLANNERS: dict[tuple[str, Pipeline], Planner] = {}


def _planner(method: str, pipeline: Pipeline) -> Planner:
    """The worker's planner for a method ("fsto": Stage 1 warm start, "straight": the competitor)
    of a pipeline."""
    planner = _PLANNERS.get((method, pipeline))
    if planner is None:
        planner = _PLANNERS[(method, pipeline)] = Planner(pipeline.settings("search" if method == "fsto" else "straight"))
    return planner


# How far the nodes may miss their own scheme's element map for the paper's node-only test.
SCHEME_TOLERANCE = 1e-4


def _scheme_residual(trajectory: Trajectory) -> float:
    """How far each node misses where the trajectory's own scheme takes the one before it."""
    if trajectory.wheelbase is None or trajectory.scheme not in SCHEMES:
        return math.inf
    states, controls = trajectory.states, trajectory.controls
    h = np.diff(trajectory.t)
    stepped = np.array(element_map(states[:-1].T, controls.T, h, trajectory.wheelbase, trajectory.scheme, trajectory.substeps)).T
    return float(np.abs(stepped - states[1:]).max())


# How long after t_f a plan's braking continuation is checked against the obstacles' motion.
BRAKING_CHECK_S = 5.0


def _summary(scenario: Scenario, result: PlanResult, cpu_s: float, wall_s: float) -> dict[str, Any]:
    s1, s2, check = result.stage1, result.stage2, result.verification
    trajectory = result.trajectory
    # The paper's test: the NLP's own nodes, under its own scheme, keep clear and in bounds.
    node_feasible = (
        s2.status == "converged"
        and check is not None
        and trajectory is not None
        and not {"bounds", "boundary conditions", "not finite"} & set(check.failures)
        and _scheme_residual(trajectory) <= SCHEME_TOLERANCE
        and (check.node_clearance is None or check.node_clearance >= -NODE_TOLERANCE)
    )
    return {
        "status": result.status.value,
        "verified": result.verified,
        "reached_goal": result.reached_goal,
        "node_feasible": bool(node_feasible),
        "cpu_s": cpu_s,
        "wall_s": wall_s,
        "stage1": {"status": s1.status.value, "cpu_s": s1.cpu_s, "wall_s": s1.time_s, "expanded": s1.expanded, "retries": s1.retries},
        "stage2": {
            "status": s2.status.value,
            "cpu_s": s2.cpu_s,
            "wall_s": s2.time_s,
            "iterations": s2.iterations,
            "cost": s2.cost,
            "return_status": s2.return_status,
            "elements": s2.elements,
        },
        "min_clearance": None if check is None else check.min_clearance,
        "certified_clearance": None if check is None else check.certified_clearance,
        "node_clearance": None if check is None else check.node_clearance,
        # How far the motion of the controls passes from the nodes (the verifier's drift).
        "drift": None if check is None else check.drift,
        "dynamics_residual": None if check is None else check.dynamics_residual,
        "final_distance": None if result.goal is None else result.goal.distance,
        # Negative when the plan ends where braking at a_max runs into an obstacle.
        "braking_clearance": None
        if trajectory is None or not scenario.obstacles
        else braking_clearance(scenario, trajectory.states[-1], BRAKING_CHECK_S, Tolerances().sample_step),
    }


def run_case(n_obstacles: int, seed: int, pipeline: Pipeline = FSTO) -> dict[str, Any]:
    """Plans Table II case (n_obstacles, seed) with both methods; the record of one JSON line."""
    scenario = pipeline.case(n_obstacles, seed)
    record: dict[str, Any] = {"n_obs": n_obstacles, "seed": seed, "pipeline": pipeline.label}
    for method in METHODS:
        planner = _planner(method, pipeline)
        cpu, wall = time.process_time(), time.perf_counter()
        result = planner.plan(scenario)
        record[method] = _summary(scenario, result, time.process_time() - cpu, time.perf_counter() - wall)
    return record


def warm_up(obstacle_counts: Iterable[int], pipeline: Pipeline = FSTO) -> None:
    """Builds the solvers a worker will need (one per N_obs and method) before timing starts."""
    for n in obstacle_counts:
        for method in METHODS:
            _planner(method, pipeline).plan(pipeline.case(n, 10**9))


def _start_worker(bench: int, obstacle_counts: Iterable[int], pipeline: Pipeline) -> None:
    """A bench worker: ends when the bench process ends, however it ends, then builds its solvers."""
    _die_with(bench)
    warm_up(obstacle_counts, pipeline)


def _die_with(parent: int) -> None:
    """Linux kills this process when ``parent`` dies (prctl PR_SET_PDEATHSIG); elsewhere a thread
    watches for it. If ``parent`` is already gone, this process exits now."""
    watched = False
    if sys.platform.startswith("linux"):
        try:
            libc = ctypes.CDLL(None, use_errno=True)
            watched = libc.prctl(_PR_SET_PDEATHSIG, signal.SIGKILL, 0, 0, 0) == 0
        except (OSError, AttributeError):
            watched = False
    if os.getppid() != parent:
        os._exit(1)
    if not watched:

        def watch() -> None:
            while os.getppid() == parent:
                time.sleep(1.0)
            os._exit(1)

        threading.Thread(target=watch, name="fsto-bench-parent-watch", daemon=True).start()


_PR_SET_PDEATHSIG = 1


def deterministic_part(record: dict[str, Any]) -> dict[str, Any]:
    """A record without its timings: what must agree between executors and runs."""

    def strip(value: Any) -> Any:
        if isinstance(value, dict):
            return {k: strip(v) for k, v in value.items() if k not in ("cpu_s", "wall_s")}
        return value

    return strip(record)  # type: ignore[no-any-return]


# --- running many cases ----------------------------------------------------------------------

Executor = Literal["process", "dask"]


@dataclass(frozen=True)
class BenchPlan:
    cases: int = 5000
    obstacles: tuple[int, ...] = tuple(range(1, 11))
    seed: int = 0
    pipeline: Pipeline = FSTO

    def case_keys(self) -> list[tuple[int, int]]:
        return [(n, self.seed + i) for n in self.obstacles for i in range(self.cases)]


def read_results(path: Path) -> list[dict[str, Any]]:
    """The records in ``path`` (none if it does not exist); a last line cut short by an
    interruption is left out. A malformed line before it is a :class:`BenchError` naming it."""
    if not path.exists():
        return []
    try:
        with open(path, "rb") as file:
            return _parse_records(path, file.read())[0]
    except OSError as err:
        raise BenchError(f"{path}: cannot read the records ({err.strerror or err})") from None


def _parse_records(path: Path, data: bytes) -> tuple[list[dict[str, Any]], int]:
    """The records of a results file's bytes, and the length of its complete lines."""
    records: list[dict[str, Any]] = []
    complete = 0
    lines = data.split(b"\n")
    for number, line in enumerate(lines, start=1):
        last = number == len(lines)
        if last and not line:
            break
        try:
            record = json.loads(line)
        except (json.JSONDecodeError, UnicodeDecodeError):
            if last:
                break  # cut short by an interruption: the case runs again
            raise BenchError(f"{path}: line {number} is not JSON; only the last line may be cut short") from None
        if not _is_record(record):
            raise BenchError(f"{path}: line {number} is not a bench record (an object with integer n_obs and seed)")
        if last:
            break  # complete JSON without its newline: also cut short
        records.append(record)
        complete += len(line) + 1
    return records, complete


def _is_record(record: object) -> bool:
    return (
        isinstance(record, dict)
        and all(isinstance(record.get(key), int) and not isinstance(record.get(key), bool) for key in ("n_obs", "seed"))
        and isinstance(record.get("pipeline", "fsto"), str)
        and isinstance(record.get("fsto"), dict)
    )


def _lock(sink: BinaryIO, path: Path) -> None:
    """Holds an exclusive lock on the open results file for as long as it is open (POSIX)."""
    try:
        import fcntl
    except ImportError:
        return
    try:
        fcntl.flock(sink.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        raise BenchError(f"{path} is being written by another fsto bench; wait for it to end or use another --results file") from None


def run(
    plan: BenchPlan,
    results: Path,
    *,
    workers: int,
    executor: Executor = "process",
    scheduler: str | None = None,
    progress: Callable[[int, int], None] | None = None,
) -> list[dict[str, Any]]:
    """Runs the cases of ``plan`` not yet in ``results``, appending each record as it completes;
    returns every record of ``plan`` (old and new) in the plan's order.

    The file is locked while the bench runs, and only ever appended to: a last line cut short by
    an interruption is cut off (truncating the file to its complete lines), then the case runs
    again. When a worker dies (killed, out of memory), a new pool runs the cases left, up to
    ``POOL_STARTS`` pools; then the run ends with a :class:`BenchError`, every record kept, and
    running again resumes."""
    try:
        sink = results.open("a+b")
    except OSError as err:
        raise BenchError(f"{results}: cannot open the records file ({err.strerror or err})") from None
    with sink:
        _lock(sink, results)
        sink.seek(0)
        existing, complete = _parse_records(results, sink.read())
        sink.seek(0, os.SEEK_END)
        if sink.tell() != complete:
            sink.truncate(complete)
            sink.seek(complete)
        return _run(plan, results, sink, existing, workers, executor, scheduler, progress)


def _run(
    plan: BenchPlan,
    results: Path,
    sink: BinaryIO,
    existing: list[dict[str, Any]],
    workers: int,
    executor: Executor,
    scheduler: str | None,
    progress: Callable[[int, int], None] | None,
) -> list[dict[str, Any]]:
    others = {r.get("pipeline", "fsto") for r in existing} - {plan.pipeline.label}
    if others:
        raise BenchError(
            f"{results} holds records of the {sorted(others)} pipeline; use another --results file for {plan.pipeline.label!r}"
        )
    done = {(r["n_obs"], r["seed"]): r for r in existing}
    todo = [key for key in plan.case_keys() if key not in done]
    runner = _dask_records if executor == "dask" else _process_records
    if progress:
        progress(0, len(todo))
    count = 0
    # A worker that dies takes its cases with it: a new pool runs what is left, a few times over.
    for pools in range(1, POOL_STARTS + 1):
        left = [key for key in todo if key not in done]
        try:
            for record in runner(left, workers, scheduler, plan.pipeline):
                sink.write((json.dumps(record) + "\n").encode())
                sink.flush()
                done[(record["n_obs"], record["seed"])] = record
                count += 1
                if progress:
                    progress(count, len(todo))
            break
        except BrokenProcessPool:
            if pools == POOL_STARTS:
                raise BenchError(
                    f"worker processes died (killed, or out of memory) in {POOL_STARTS} pools in a row, after {count} new records; "
                    f"every record so far is kept in {results}: run the same command again to resume"
                ) from None
    return [done[key] for key in plan.case_keys()]


# How many worker pools a bench starts before it gives up on workers that keep dying.
POOL_STARTS = 3


def _process_records(todo: list[tuple[int, int]], workers: int, scheduler: str | None, pipeline: Pipeline) -> Iterator[dict[str, Any]]:
    if not todo:
        return
    # Spawned workers start clean instead of inheriting the parent's CasADi state.
    counts = sorted({n for n, _ in todo})
    with ProcessPoolExecutor(
        max_workers=workers, mp_context=get_context("spawn"), initializer=_start_worker, initargs=(os.getpid(), counts, pipeline)
    ) as pool:
        pending: set[Future[dict[str, Any]]] = set()
        queue = iter(todo)
        window = 4 * workers
        for key in queue:
            pending.add(pool.submit(run_case, *key, pipeline))
            if len(pending) >= window:
                break
        while pending:
            finished, pending = wait(pending, return_when=FIRST_COMPLETED)
            for future in finished:
                yield future.result()
                following = next(queue, None)
                if following is not None:
                    pending.add(pool.submit(run_case, *following, pipeline))


def _dask_records(todo: list[tuple[int, int]], workers: int, scheduler: str | None, pipeline: Pipeline) -> Iterator[dict[str, Any]]:
    try:
        # An optional dependency, used through its documented API only.
        distributed: Any = importlib.import_module("distributed")
    except ImportError:
        raise BenchError('the dask executor needs dask.distributed: pip install "dask[distributed]"') from None
    if not todo:
        return
    cluster = None
    if scheduler is None:
        # A nanny sets its pre-spawn environment (MALLOC_TRIM_THRESHOLD_=65536 and one BLAS thread
        # by default) in its own process, which here is the bench's, and in its worker, where glibc
        # then returns memory on nearly every free. The local workers get the process executor's
        # environment instead, and the bench's process keeps its own. Their event loops also keep
        # quiet: the sampling profiler and the 20 ms tick take the GIL from the planning thread,
        # and on a machine with a worker per core every such wake-up delays a plan.
        dask: Any = importlib.import_module("dask")
        environment = dict(os.environ)
        try:
            with dask.config.set(LOCAL_WORKER_CONFIG):
                cluster = distributed.LocalCluster(
                    n_workers=workers, threads_per_worker=1, processes=True, dashboard_address=None, host="127.0.0.1"
                )
        finally:
            os.environ.clear()
            os.environ.update(environment)
    client = distributed.Client(scheduler or cluster)
    try:
        client.run(warm_up, sorted({n for n, _ in todo}), pipeline)
        # Tasks of a few cases each: a task costs the scheduler about a millisecond, a case tens.
        size = max(1, min(TASK_CASES, len(todo) // (4 * max(1, workers))))
        chunks = [todo[i : i + size] for i in range(0, len(todo), size)]
        futures = client.map(run_cases, chunks, [pipeline] * len(chunks), pure=False)
        for future in distributed.as_completed(futures):
            yield from future.result()
    finally:
        client.close()
        if cluster is not None:
            cluster.close()


# The most cases one Dask task runs.
TASK_CASES = 8
# The local cluster's workers: the process executor's environment, and no periodic work that
# competes with the plans for the GIL (the dashboard's profiles, event-loop ticks, monitors).
LOCAL_WORKER_CONFIG: dict[str, Any] = {
    "distributed.nanny.pre-spawn-environ": {},
    "distributed.worker.profile.enabled": False,
    "distributed.admin.tick.interval": "1s",
    "distributed.admin.system-monitor.interval": "5s",
    "distributed.worker.memory.monitor-interval": "1s",
}


def run_cases(keys: list[tuple[int, int]], pipeline: Pipeline = FSTO) -> list[dict[str, Any]]:
    """The records of several cases (one Dask task)."""
    return [run_case(n, seed, pipeline) for n, seed in keys]


# --- the table -------------------------------------------------------------------------------


def _stats(values: Iterable[float]) -> dict[str, float]:
    array = np.asarray(list(values), dtype=np.float64)
    if array.size == 0:
        return {"mean": math.nan, "median": math.nan, "max": math.nan, "p99": math.nan}
    return {
        "mean": float(array.mean()),
        "median": float(np.median(array)),
        "max": float(array.max()),
        "p99": float(np.percentile(array, 99)),
    }


def summarize(records: list[dict[str, Any]]) -> dict[int, dict[str, Any]]:
    """Per N_obs: the figures of Table II and the extra ones (medians, wall times, both success
    counts, FSTO / competitor time ratio)."""
    table: dict[int, dict[str, Any]] = {}
    for n in sorted({r["n_obs"] for r in records}):
        rows = [r for r in records if r["n_obs"] == n]
        found = [r for r in rows if r["fsto"]["stage1"]["status"] == "found"]
        row: dict[str, Any] = {"cases": len(rows), "found": len(found)}
        row["stage1"] = _stats(r["fsto"]["stage1"]["cpu_s"] for r in rows)
        row["stage1_wall"] = _stats(r["fsto"]["stage1"]["wall_s"] for r in rows)
        row["stage2"] = _stats(r["fsto"]["stage2"]["cpu_s"] for r in found)
        row["stage2_wall"] = _stats(r["fsto"]["stage2"]["wall_s"] for r in found)
        row["plan_wall"] = _stats(r["fsto"]["wall_s"] for r in found)
        row["straight"] = _stats(r["straight"]["stage2"]["cpu_s"] for r in rows)
        row["straight_wall"] = _stats(r["straight"]["stage2"]["wall_s"] for r in rows)
        row["stage1_success"] = len(found) / len(rows)
        row["stage2_verified"] = sum(r["fsto"]["verified"] for r in found) / max(len(found), 1)
        row["stage2_node"] = sum(r["fsto"]["node_feasible"] for r in found) / max(len(found), 1)
        row["straight_verified"] = sum(r["straight"]["verified"] for r in rows) / len(rows)
        row["straight_node"] = sum(r["straight"]["node_feasible"] for r in rows) / len(rows)
        row["ratio"] = (row["stage1"]["mean"] + row["stage2"]["mean"]) / row["straight"]["mean"]
        row["cost"] = _stats(r["fsto"]["stage2"]["cost"] for r in found if r["fsto"]["verified"])
        verified = [r["fsto"] for r in found if r["fsto"]["verified"]]
        # Older records lack the figure; a plan without obstacles cannot run into one.
        doomed = [f for f in verified if (f.get("braking_clearance") or 0.0) < 0.0]
        row["braking_unsafe"] = len(doomed) / max(len(verified), 1)
        judged = [f["reached_goal"] for f in verified if f.get("reached_goal") is not None]
        row["reached_goal"] = sum(judged) / len(judged) if judged else math.nan
        row["final_distance"] = _stats(f["final_distance"] for f in verified)
        table[n] = row
    return table


def _percentile(values: FloatArray, q: float) -> str:
    return "-" if not len(values) else f"{np.percentile(values, q):+.2f}"


def compare(records: list[dict[str, Any]], baseline: list[dict[str, Any]]) -> str:
    """Markdown: FSTO's results in ``records`` against those of another pipeline's run on the
    same cases: verified success of each, and on the cases both solved (``records`` verified, the
    other converged to a point that passes its own test, the paper's at the nodes), the
    distribution of the differences in cost (5) and in final distance to the goal."""
    base = {(r["n_obs"], r["seed"]): r["fsto"] for r in baseline}
    label, other = records[0]["pipeline"] if records else "-", baseline[0]["pipeline"] if baseline else "-"
    if label == other:
        label, other = "this run", "the other run"
    lines = [
        f"{label} against {other} on the cases both ran (FSTO method). Differences are {label} minus {other}, over the",
        f"cases both solved ({label} verified, {other} node-feasible): cost (5) in m^2 + rad^2, final distance of P to the goal in m.",
        "",
        f"| N_obs | cases | {label} verified | {other} verified | {other} node-feasible | both solved | cost diff median "
        "| cost diff p10 / p90 "
        "| cost no worse | distance diff median | distance diff p90 |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for n in sorted({r["n_obs"] for r in records}):
        pairs = [(r["fsto"], base[(n, r["seed"])]) for r in records if r["n_obs"] == n and (n, r["seed"]) in base]
        if not pairs:
            continue
        both = [(a, b) for a, b in pairs if a["verified"] and b["node_feasible"]]
        cost = np.array([a["stage2"]["cost"] - b["stage2"]["cost"] for a, b in both])
        distance = np.array([a["final_distance"] - b["final_distance"] for a, b in both])
        lines.append(
            "| "
            + " | ".join(
                [
                    str(n),
                    str(len(pairs)),
                    _pct(sum(a["verified"] for a, _ in pairs) / len(pairs)),
                    _pct(sum(b["verified"] for _, b in pairs) / len(pairs)),
                    _pct(sum(b["node_feasible"] for _, b in pairs) / len(pairs)),
                    str(len(both)),
                    _percentile(cost, 50),
                    f"{_percentile(cost, 10)} / {_percentile(cost, 90)}",
                    "-" if not len(cost) else _pct(float(np.mean(cost <= 1e-6))),
                    _percentile(distance, 50),
                    _percentile(distance, 90),
                ]
            )
            + " |"
        )
    return "\n".join(lines) + "\n"


def _pct(value: float) -> str:
    return f"{100 * value:.1f} %"


def _ms(value: float) -> str:
    return "-" if math.isnan(value) else f"{1e3 * value:.1f}"


def render(table: dict[int, dict[str, Any]], machine: str, family: str = "table2") -> str:
    """Markdown: Table II with the paper's figure beside each of ours (on the Table II family;
    ours alone on another), then the extra figures."""
    paper_table = PAPER_TABLE2 if family == "table2" else {}
    title = "Table II reproduced" if family == "table2" else f"Table II's figures on the {family} family"
    cell = "Each cell: fsto / paper. " if family == "table2" else ""
    lines = [
        f"{title} ({machine}). {cell}Times are CPU ms of the planning thread;",
        "Stage 2 success counts the cases where Stage 1 succeeded and is fsto's continuous-time verified success.",
        "",
        "| N_obs | cases | S1 success | S1 avg | S1 max | S1 p99 | S2 success | S2 avg | S2 max | S2 p99 "
        "| competitor success | comp. avg | comp. max | comp. p99 |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for n, row in table.items():
        paper = paper_table.get(n)
        cells = [str(n), str(row["cases"])]
        for key, success, index in (
            ("stage1", "stage1_success", 0),
            ("stage2", "stage2_verified", 1),
            ("straight", "straight_verified", 2),
        ):
            ours = [_pct(row[success]), _ms(row[key]["mean"]), _ms(row[key]["max"]), _ms(row[key]["p99"])]
            if paper is None:
                cells += ours
            else:
                theirs = paper[index]
                cells += [f"{ours[0]} / {theirs[0]:.1f} %"] + [f"{o} / {1e3 * t:.0f}" for o, t in zip(ours[1:], theirs[1:])]
        lines.append("| " + " | ".join(cells) + " |")
    lines += [
        "",
        "Beside it: medians (CPU ms), wall-time medians and p99 (ms; S2 is the last Stage 2 of a plan, plan the whole",
        "plan() call with every retry), success counted two ways (node-only = the paper's",
        "test at the NLP nodes; verified = fsto's continuous-time verifier), and the ratio of FSTO's average time",
        "(Stage 1 + Stage 2) to the competitor's, the median cost (5) of FSTO's verified plans, and the share of those",
        f"that end where braking at a_max runs into an obstacle within {BRAKING_CHECK_S:g} s after t_f (ends unsafe);",
        "of those, the median distance of P from the goal at t_f (m) and the share within the goal tolerance (reached).",
        "",
        "| N_obs | S1 median | S2 median | comp. median | S2 wall median | S2 wall p99 | plan wall median | plan wall p99 "
        "| comp. wall median "
        "| S2 node-only | S2 verified | comp. node-only | comp. verified | FSTO / comp. time | S2 cost median | S2 ends unsafe "
        "| final distance median | reached goal |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for n, row in table.items():
        lines.append(
            "| "
            + " | ".join(
                [
                    str(n),
                    _ms(row["stage1"]["median"]),
                    _ms(row["stage2"]["median"]),
                    _ms(row["straight"]["median"]),
                    _ms(row["stage2_wall"]["median"]),
                    _ms(row["stage2_wall"]["p99"]),
                    _ms(row["plan_wall"]["median"]),
                    _ms(row["plan_wall"]["p99"]),
                    _ms(row["straight_wall"]["median"]),
                    _pct(row["stage2_node"]),
                    _pct(row["stage2_verified"]),
                    _pct(row["straight_node"]),
                    _pct(row["straight_verified"]),
                    f"{row['ratio']:.2f}",
                    "-" if math.isnan(row["cost"]["median"]) else f"{row['cost']['median']:.2f}",
                    _pct(row["braking_unsafe"]),
                    "-" if math.isnan(row["final_distance"]["median"]) else f"{row['final_distance']['median']:.2f}",
                    "-" if math.isnan(row["reached_goal"]) else _pct(row["reached_goal"]),
                ]
            )
            + " |"
        )
    return "\n".join(lines) + "\n"


def machine_description(workers: int) -> str:
    return f"{os.cpu_count()} cores, {workers} worker process{'es' if workers != 1 else ''}"
