"""The ``fsto`` command line."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from fsto.errors import FstoError
from fsto.rough import rough_plan
from fsto.scenarios import paper_example

EXIT_OK, EXIT_SEARCH_FAILED, EXIT_BAD_INPUT = 0, 3, 2


def _demo(args: argparse.Namespace) -> int:
    scenario = paper_example(args.seed, args.obstacles)
    plan = rough_plan(scenario)
    result = plan.result
    print(f"paper example (seed {args.seed}): {len(scenario.obstacles)} obstacles, 40 m x 10 m, t_f = 40 s")
    print(f"grid {plan.grid.nx} x {plan.grid.ny} x {plan.grid.nt} nodes, {plan.occupancy.count_occupied()} occupied (swept)")
    print(f"stage 1: {result.status}, {result.expanded} nodes expanded in {result.time_s * 1e3:.3f} ms")
    if args.output is not None:
        args.output.mkdir(parents=True, exist_ok=True)
        scenario.save(args.output / "scenario.json")
        print(f"wrote {args.output / 'scenario.json'}")
    if not result.found:
        print(f"no path: stuck after t = {plan.grid.ts()[result.deepest_layer]:.1f} s")
        return EXIT_SEARCH_FAILED
    print(f"rough path ends at ({result.x[-1]:.1f}, {result.y[-1]:.1f}), cost {result.cost:.3f}")
    return EXIT_OK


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
