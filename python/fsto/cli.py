"""The ``fsto`` command line."""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

from fsto.errors import FstoError
from fsto.model import Scenario
from fsto.planner import Planner
from fsto.result import PlanResult, PlanStatus
from fsto.scenarios import paper_example

EXIT_OK, EXIT_BAD_INPUT, EXIT_SEARCH_FAILED, EXIT_NLP_FAILED, EXIT_VERIFICATION_FAILED = 0, 2, 3, 4, 5
EXIT_CODES = {
    PlanStatus.SUCCESS: EXIT_OK,
    PlanStatus.SEARCH_FAILED: EXIT_SEARCH_FAILED,
    PlanStatus.NLP_FAILED: EXIT_NLP_FAILED,
    PlanStatus.VERIFICATION_FAILED: EXIT_VERIFICATION_FAILED,
}


def describe(scenario: Scenario, result: PlanResult) -> str:
    """A few lines a person reads: status, stage times, iterations, distance to goal, clearance."""
    lines = [f"status: {result.status.value}"]
    s1, s2 = result.stage1, result.stage2
    lines.append(f"stage 1: {s1.status} in {s1.time_s * 1e3:.2f} ms ({s1.expanded} nodes expanded)")
    if s2.status != "skipped":
        built = f", of which {s2.build_time_s * 1e3:.0f} ms building the solver" if s2.build_time_s else ""
        lines.append(f"stage 2: {s2.status} ({s2.solver}: {s2.return_status}) after {s2.iterations} iterations in {s2.time_s * 1e3:.1f} ms{built}")
    if result.trajectory is not None:
        end = result.trajectory
        gap = math.hypot(end.x[-1] - scenario.goal.x, end.y[-1] - scenario.goal.y)
        lines.append(f"final position ({end.x[-1]:.2f}, {end.y[-1]:.2f}), {gap:.2f} m from the goal, cost {s2.cost:.3f}")
    check = result.verification
    if check is not None:
        if check.min_clearance is not None:
            lines.append(f"minimum clearance {check.min_clearance:.3f} m at t = {check.min_clearance_time:.2f} s "
                         f"(certified lower bound {check.certified_clearance:.3f} m)")
        lines.append("verifier: " + ("passed" if check.passed else "rejects " + ", ".join(check.failures)))
    return "\n".join(lines)


def _demo(args: argparse.Namespace) -> int:
    scenario = paper_example(args.seed, args.obstacles)
    print(f"paper example (seed {args.seed}): {len(scenario.obstacles)} obstacles, 40 m x 10 m, t_f = 40 s")
    result = Planner().plan(scenario)
    print(describe(scenario, result))
    if args.output is not None:
        args.output.mkdir(parents=True, exist_ok=True)
        scenario.save(args.output / "scenario.json")
        (args.output / "result.json").write_text(result.to_json(indent=1))
        print(f"wrote {args.output / 'scenario.json'} and {args.output / 'result.json'}")
    return EXIT_CODES[result.status]


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="fsto", description="First search, then optimize: AGV trajectory planning.")
    parser.add_argument("--debug", action="store_true", help="show tracebacks")
    commands = parser.add_subparsers(dest="command", required=True)
    demo = commands.add_parser("demo", help="plan the paper's Section V.A example")
    demo.add_argument("--seed", type=int, default=0)
    demo.add_argument("--obstacles", type=int, default=3)
    demo.add_argument("--output", type=Path, default=None, help="directory for the scenario file")
    demo.set_defaults(run=_demo)
    args = parser.parse_args(argv)
    try:
        code: int = args.run(args)
        return code
    except (FstoError, ValueError) as err:
        if args.debug:
            raise
        print(f"fsto: error: {err}", file=sys.stderr)
        return EXIT_BAD_INPUT


if __name__ == "__main__":
    sys.exit(main())
