"""A solver that does not return: the plan goes on without it, within its budget, and the solver
rejoins the pool if it ever returns."""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys
import threading
import time

import pytest

from fsto import OcpSettings, Planner, PlannerSettings, PlanStatus, SolverError
from fsto.ocp import ProblemShape, TrajectoryProblem
from fsto.planner.watchdog import MAX_STALLED_THREADS, STALLED_NICENESS, _SolverThread
from fsto.scenarios import paper_example
from regressions import DATA

# fatrop never returns on this fuzzed scenario (3600 s horizon, h = 45 s) with the paper's squared
# collision rows and explicit Euler: its search-direction loop keeps failing to factorize (with
# distance rows it converges). The map is left out: over elements of 45 s the inset the nodes
# would keep leaves no room in it. It stalls from the rough path of the forward moves on 80 such
# elements (``max_element_s=None``), with which it was found. The child process is ended after the
# test, stuck thread and all.
CHILD = """
import json, sys, time
from fsto import OcpSettings, Planner, PlannerSettings, SearchSettings
from fsto.scenario_file import load
scenario = load(sys.argv[1])
ocp = OcpSettings(solver="fatrop", collision_rows="squared", scheme="euler", keep_in_map=False, max_element_s=None)
settings = PlannerSettings(
    search=SearchSettings(moves="forward"), ocp=ocp, retry_waits=(), retry_moves=(), retry_elements=(), retry_hold=False
)
report = {}
for name, budget in (("budget", 0.5), ("none", None)):
    planner = Planner(settings)
    if budget is not None:
        planner.prepare([len(scenario.obstacles)])  # a budgeted plan builds no solver
    began = time.perf_counter()
    result = planner.plan(scenario, budget_s=budget)
    report[name] = [result.status.value, result.stage2.status, result.stage2.solver, result.stage2.attempts,
                    result.stage2.return_status, time.perf_counter() - began, result.stage2.build_time_s]
print(json.dumps(report))
"""


@pytest.mark.slow
def test_a_fatrop_stall_ends_in_the_budget_or_falls_back_to_ipopt() -> None:
    run = subprocess.run([sys.executable, "-c", CHILD, str(DATA / "fatrop_stall.json")], capture_output=True, text=True, timeout=240)
    assert run.returncode == 0, run.stderr
    report = json.loads(run.stdout)
    status, stage2, solver, attempts, why, *_ = report["budget"]
    assert (status, stage2, attempts) == ("deadline", "stalled", 1)
    # The plan waits for a late solve at most the rest of its budget and a millisecond.
    waited = re.search(r"fatrop did not return within ([0-9.]+) s", why)
    assert waited is not None and float(waited.group(1)) <= 0.5 + 0.001
    # Without a budget the fallback solvers' attempt runs IPOPT; its explicit-Euler nodes do not verify.
    status, stage2, solver, attempts, *_ = report["none"]
    assert (status, stage2, solver, attempts) == ("verification_failed", "converged", "ipopt", 1)


def test_a_solver_left_behind_rejoins_the_pool_when_it_returns(monkeypatch: pytest.MonkeyPatch) -> None:
    release = threading.Event()
    original = TrajectoryProblem.solve

    held_on: list[int] = []

    def held(self: TrajectoryProblem, *args: object, **kwargs: object) -> object:
        held_on.append(threading.get_native_id())
        assert release.wait(30)
        return original(self, *args, **kwargs)  # type: ignore[arg-type]

    # fatrop runs on a watched thread (the Riccati solver, which cannot stall, on the caller's).
    planner = Planner(
        PlannerSettings(ocp=OcpSettings(solver="fatrop", fallback=()), retry_waits=(), retry_moves=(), retry_hold=False, retry_elements=())
    )
    scenario = paper_example()
    assert planner.plan(scenario).success
    shape = ProblemShape.of(scenario, planner.settings.ocp)
    assert planner.solver_count(shape) == 1
    monkeypatch.setattr(TrajectoryProblem, "solve", held)
    # Without a budget a solve may take four times its iteration cap at the learnt rate, and at
    # least a second, before the plan goes on without it.
    result = planner.plan(scenario)
    assert result.status is PlanStatus.NLP_FAILED and result.stage2.status == "stalled" and result.trajectory is None
    waited = re.search(r"fatrop did not return within ([0-9.]+) s", result.stage2.return_status)
    # The message gives three digits: 1.17 s for a wait of 1.166 s, as CI once printed.
    assert waited is not None and 1.0 <= float(waited.group(1)) <= result.stage2.time_s + 0.005
    assert planner.solver_count(shape) == 0  # still with its thread
    # The stuck thread spins at the lowest priority, off the cores other work needs.
    assert os.getpriority(os.PRIO_PROCESS, held_on[0]) == STALLED_NICENESS
    release.set()
    deadline = time.perf_counter() + 30
    while (planner.solver_count(shape) == 0 or held_on[0] in alive()) and time.perf_counter() < deadline:
        time.sleep(0.01)
    # The solver rejoins the pool; its demoted thread retires instead.
    assert planner.solver_count(shape) == 1 and held_on[0] not in alive()
    monkeypatch.undo()
    assert planner.plan(scenario).success


def alive() -> set[int | None]:
    return {thread.native_id for thread in threading.enumerate()}


def test_past_the_bound_on_stalled_threads_a_casadi_solve_is_refused(monkeypatch: pytest.MonkeyPatch) -> None:
    planner = Planner(PlannerSettings(ocp=OcpSettings(solver="fatrop", fallback=()), retry_waits=(), retry_moves=()))
    monkeypatch.setattr(_SolverThread, "stalled", MAX_STALLED_THREADS)
    with pytest.raises(SolverError, match=f"{MAX_STALLED_THREADS} fatrop solves have not returned and still hold their threads"):
        planner.plan(paper_example())
    # The Riccati solver runs on the caller's thread and cannot stall: it is never refused.
    assert Planner().plan(paper_example()).success
    monkeypatch.setattr(_SolverThread, "stalled", MAX_STALLED_THREADS - 1)
    assert planner.plan(paper_example()).success
