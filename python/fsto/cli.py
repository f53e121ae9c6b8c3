"""The ``fsto`` command line: ``fsto demo``, ``fsto plan``, ``fsto show``, ``fsto simulate``, ``fsto fleet``,
``fsto bench``."""

from __future__ import annotations

import argparse
import importlib.util
import json
import math
import os
import sys
import tempfile
import time
from collections.abc import Callable
from dataclasses import replace
from pathlib import Path
from typing import TypeVar

import numpy as np

from fsto import __version__, output
from fsto.errors import FstoError, InvalidInputError, OutputError, shown
from fsto.model import Scenario
from fsto.ocp import SOLVERS, OcpSettings
from fsto.planner import Planner, PlannerSettings
from fsto.progress import Progress
from fsto.result import PlanResult, PlanStatus, Trajectory
from fsto.scenarios import FAMILIES, paper_example, warehouse_case

EXIT_OK, EXIT_BAD_INPUT, EXIT_SEARCH_FAILED, EXIT_NLP_FAILED, EXIT_VERIFICATION_FAILED, EXIT_DEADLINE, EXIT_UNSAFE, EXIT_INFEASIBLE = (
    0,
    2,
    3,
    4,
    5,
    6,
    7,
    8,
)
EXIT_OUTPUT, EXIT_GOAL_NOT_REACHED, EXIT_FLEET_FAILED, EXIT_INTERRUPTED = 9, 10, 11, 130
T = TypeVar("T")
EXIT_CODES = {
    PlanStatus.SUCCESS: EXIT_OK,
    PlanStatus.SEARCH_FAILED: EXIT_SEARCH_FAILED,
    PlanStatus.NLP_FAILED: EXIT_NLP_FAILED,
    PlanStatus.VERIFICATION_FAILED: EXIT_VERIFICATION_FAILED,
    PlanStatus.DEADLINE: EXIT_DEADLINE,
    PlanStatus.INFEASIBLE: EXIT_INFEASIBLE,
    PlanStatus.GOAL_NOT_REACHED: EXIT_GOAL_NOT_REACHED,
}
EXIT_HELP = """exit codes:
  0  success (verified)
  2  bad input: missing or malformed file, invalid scenario, missing optional dependency
  3  Stage 1 found no path (or the start is blocked)
  4  Stage 2: the NLP solver did not converge
  5  the verifier rejected the optimized trajectory
  6  the time budget ran out first (--budget-ms)
  7  simulate, fleet --period: the executed motion came closer to an obstacle than allowed (not safe)
  8  Stage 2 is infeasible: no motion from the start can meet some constraint (proved, no solve)
  9  an output could not be written (the message says where the result was kept)
 10  a verified trajectory that ends farther from the goal than --goal-tolerance
 11  fleet: some vehicle has no verified plan clear of the others
130  interrupted (Ctrl-C)

outputs: --output DIR is a folder in every command; file options (--result, --plot, --image,
--table) name single files. Existing files are never replaced without --force, inputs never."""


def describe(scenario: Scenario, result: PlanResult) -> str:
    """A few lines a person reads: status, stage times, iterations, distance to goal, clearance."""
    lines = [f"status: {result.status.value}"]
    s1, s2 = result.stage1, result.stage2
    retried = f"; the last of {s1.retries + 1} runs, {result.time_s * 1e3:.1f} ms in all" if s1.retries else ""
    held = ", holding at the start through an obstacle there" if s1.hold else ""
    lines.append(f"stage 1: {s1.status.value} in {s1.time_s * 1e3:.2f} ms ({s1.expanded} nodes expanded){held}{retried}")
    if s2.status != "skipped":
        built = f", of which {s2.build_time_s * 1e3:.0f} ms building the solver" if s2.build_time_s else ""
        straight = " from the straight line" if s2.init == "straight" else ""
        lines.append(
            f"stage 2: {s2.status.value} ({s2.solver}: {s2.return_status}) after {s2.iterations} iterations on {s2.elements} elements "
            f"in {s2.time_s * 1e3:.1f} ms{straight}{built}"
        )
    if result.trajectory is not None:
        end = result.trajectory
        goal_pose, goal = scenario.goal, result.goal
        gap = goal.distance if goal is not None else math.hypot(end.x[-1] - goal_pose.x, end.y[-1] - goal_pose.y)
        if not scenario.map.contains(goal_pose.x, goal_pose.y):
            outside = " (the goal lies outside the map)"
        elif not scenario.map.contains(*goal_pose.centre(scenario.vehicle.centre_offset)):
            outside = " (at the goal the body's centre would lie outside the map, where it may not go)"
        else:
            outside = ""
        if goal is not None and goal.tolerance is not None:
            outside += f", {'within' if goal.reached else 'farther than'} the {goal.tolerance:g} m goal tolerance"
        lines.append(f"final position ({end.x[-1]:.2f}, {end.y[-1]:.2f}), {gap:.2f} m from the goal{outside}, cost {s2.cost:.3f}")
    check = result.verification
    if check is not None:
        if check.min_clearance is not None:
            lines.append(
                f"minimum clearance {check.min_clearance:.3f} m at t = {check.min_clearance_time:.2f} s "
                f"(certified lower bound {check.certified_clearance:.3f} m)"
            )
        lines.append("verifier: " + ("passed" if check.passed else "rejects " + ", ".join(check.failures)))
    return "\n".join(lines)


# What a file option's name ends with: a folder given with one of these is a file meant.
FILE_SUFFIXES = (".json", ".jsonl", ".png", ".gif", ".md")


class Outputs:
    """The files a command writes, each checked before the command starts its work: not one of
    its inputs, not an existing file unless ``--force``, in a writable folder."""

    def __init__(self, args: argparse.Namespace, *inputs: Path | None) -> None:
        self.force: bool = args.force
        self.inputs = tuple(path for path in inputs if path is not None)
        self.claimed: set[Path] = set()

    def file(self, path: Path) -> Path:
        target = output.check_target(path, overwrite=self.force, inputs=self.inputs)
        where = target.resolve()
        if where in self.claimed:
            raise OutputError(target, "is named twice in this command; give each output its own name")
        self.claimed.add(where)
        return target

    def folder(self, directory: Path, names: list[str], option: str | None = None) -> list[Path]:
        """Creates ``directory`` and checks the files ``names`` in it; ``option`` is the command's
        file option, named when a file seems meant."""
        if directory.suffix.lower() in FILE_SUFFIXES and not directory.is_dir():
            instead = f"for one file use {option}" if option else "give a folder name"
            raise OutputError(directory, f"--output is a folder in every command; {instead}")
        output.makedirs(directory)
        return [self.file(directory / name) for name in names]


def _wrote(path: str | os.PathLike[str]) -> None:
    """Notices go to stderr, so that stdout holds only what the command prints (--json, the table)."""
    print(f"wrote {os.fspath(path)}", file=sys.stderr)


def _plotting_available() -> bool:
    return importlib.util.find_spec("matplotlib") is not None


def _save_result(result: PlanResult, path: Path, force: bool) -> None:
    """Writes the result; if it cannot, keeps it in a new file in the temporary folder (or, failing
    that, on stdout) and raises :class:`OutputError` saying where."""
    try:
        result.save(path, overwrite=force)
        _wrote(path)
    except OutputError as err:
        text = result.to_json(indent=1) + "\n"
        try:
            handle, kept = tempfile.mkstemp(prefix="fsto-result-", suffix=".json")
            with os.fdopen(handle, "w") as file:
                file.write(text)
        except OSError:
            sys.stdout.write(text)
            raise OutputError(path, f"{err.reason}; the result is printed above") from None
        raise OutputError(path, f"{err.reason}; the result is kept in {kept}") from None


def _figures(scenario: Scenario, result: PlanResult | Trajectory | None, directory: Path, force: bool) -> None:
    from fsto.plot import PlottingUnavailableError, save_figures

    try:
        for name in save_figures(scenario, result, directory, overwrite=force):
            _wrote(name)
    except PlottingUnavailableError as err:
        print(f"no figures: {err}", file=sys.stderr)


def _demo(args: argparse.Namespace) -> int:
    if args.output is not None:
        from fsto.plot import figure_names

        figures = figure_names(motion=True, controls=True) if _plotting_available() else []
        Outputs(args).folder(args.output, ["scenario.json", "result.json", *figures], "fsto plan --result FILE")
    if args.scene == "warehouse":
        scenario = warehouse_case(10 if args.obstacles is None else args.obstacles, args.seed)
        pieces = len(scenario.static)
        print(
            f"warehouse (seed {args.seed}): {len(scenario.obstacles)} movers, {len(scenario.static.polygons)} shelf polygons and a map "
            f"image ({pieces} convex pieces in all), 60 m x 40 m, t_f = 60 s"
        )
    else:
        scenario = paper_example(args.seed, 3 if args.obstacles is None else args.obstacles)
        print(f"paper example (seed {args.seed}): {len(scenario.obstacles)} obstacles, 40 m x 10 m, t_f = 40 s")
    result = Planner(PlannerSettings(goal_tolerance=args.goal_tolerance)).plan(scenario)
    print(describe(scenario, result))
    if args.output is not None:
        _save_result(result, args.output / "result.json", args.force)
        scenario.save(args.output / "scenario.json", overwrite=args.force)
        _wrote(args.output / "scenario.json")
        _figures(scenario, result, args.output, args.force)
    return EXIT_CODES[result.status]


def _plan(args: argparse.Namespace) -> int:
    outputs = Outputs(args, args.scenario)
    if args.output is not None:
        from fsto.plot import figure_names

        figures = figure_names(motion=True, controls=True) if _plotting_available() else []
        outputs.folder(args.output, ["result.json", *figures], "--result FILE or --plot FILE")
    for path in (args.result, args.plot):
        if path is not None:
            outputs.file(path)
    scenario = Scenario.load(args.scenario)
    ocp = OcpSettings.paper(args.solver or "ipopt") if args.paper else OcpSettings(**({"solver": args.solver} if args.solver else {}))
    ocp = replace(ocp, terminal_safety=args.terminal_safety)
    planner = Planner(PlannerSettings(ocp=ocp, init=args.init, goal_tolerance=args.goal_tolerance)).planner_for(scenario)
    if args.budget_ms is not None:
        planner.prepare([len(scenario.obstacles)], scenario.vehicle.discs)
    result = planner.plan(scenario, budget_s=None if args.budget_ms is None else args.budget_ms / 1e3)
    if args.json:
        print(result.to_json())
    else:
        print(describe(scenario, result))
    for path in (args.result, None if args.output is None else args.output / "result.json"):
        if path is not None:
            _save_result(result, path, args.force)
    if args.plot is not None:
        from fsto import plot

        if args.plot.suffix.lower() == ".gif":
            plot.animate(scenario, result, args.plot, overwrite=args.force)
        else:
            plot.save_figure(plot.plan_views(scenario, result), args.plot, overwrite=args.force)
        _wrote(args.plot)
    if args.output is not None:
        _figures(scenario, result, args.output, args.force)
    return EXIT_CODES[result.status]


def _load_motion(path: Path) -> PlanResult | Trajectory:
    """A result file, or the executed motion of a simulation file."""
    from fsto.replan import FORMAT as SIMULATION
    from fsto.replan import Simulation

    try:
        is_simulation = json.loads(path.read_text()).get("format") == SIMULATION
    except (OSError, UnicodeDecodeError, ValueError, AttributeError):
        is_simulation = False  # PlanResult.load says what is wrong with the file
    return Simulation.load_executed(path) if is_simulation else PlanResult.load(path)


def _simulate(args: argparse.Namespace) -> int:
    from fsto.replan import PredictionNoise, Replanner, ReplanSettings

    if args.output is not None:
        Outputs(args, args.scenario).folder(args.output, ["simulation.json"])
    scenario = Scenario.load(args.scenario)
    ocp = OcpSettings(terminal_safety=args.terminal_safety)
    noise = PredictionNoise(args.noise, args.seed)
    budget = None if args.budget_ms is None else args.budget_ms / 1e3
    replanner = Replanner(PlannerSettings(ocp=ocp), ReplanSettings(args.period, args.duration, noise, budget))
    record = None if args.output is None else args.output / "simulation.json"
    run = replanner.run(scenario, record=record, overwrite=args.force, progress=Progress("cycles"))
    warm = run.warm_solve_times() * 1e3
    statuses = sorted({c.status for c in run.cycles})
    print(
        f"{len(run.cycles)} cycles every {args.period:g} s: plans {', '.join(statuses)}; "
        f"executed: {sum(c.executed == 'plan' for c in run.cycles)} new plan, "
        f"{sum(c.executed == 'previous' for c in run.cycles)} previous plan, {sum(c.executed == 'brake' for c in run.cycles)} braking"
    )
    if len(warm):
        print(f"warm re-solves: {len(warm)}, median {np.median(warm):.1f} ms, p90 {np.percentile(warm, 90):.1f} ms")
    end = run.executed
    print(
        f"final position ({end.x[-1]:.2f}, {end.y[-1]:.2f}) at t = {end.t[-1]:g} s, "
        f"{math.hypot(end.x[-1] - scenario.goal.x, end.y[-1] - scenario.goal.y):.2f} m from the goal"
    )
    clearance = "no obstacles" if run.certified_clearance is None else f"certified clearance {run.certified_clearance:.3f} m"
    print(f"closed loop: {'safe' if run.safe else 'NOT SAFE'} ({clearance} from the true obstacle motion)")
    if record is not None:
        _wrote(record)
        print(f"animate it with: fsto show {args.scenario} {args.output / 'simulation.json'} --image run.gif", file=sys.stderr)
    return EXIT_OK if run.safe else EXIT_UNSAFE


def _fleet(args: argparse.Namespace) -> int:
    from fsto.fleet import Fleet, FleetStatus, independent, plan_fleet, verify_fleet

    fleet = Fleet.load(args.fleet)
    if args.output is not None:
        names = [f"result-{i}.json" for i in range(len(fleet.vehicles))]
        Outputs(args, args.fleet).folder(args.output, [*names, *(["fleet.png", "fleet.gif"] if _plotting_available() else [])])
    planner = Planner(PlannerSettings(goal_tolerance=args.goal_tolerance))
    result = plan_fleet(fleet, planner, budget_s=None if args.budget_ms is None else args.budget_ms / 1e3)
    took = f"{result.time_s * 1e3:.0f} ms, order {list(result.order)}, {result.rounds} round(s)"
    print(f"fleet of {len(fleet.vehicles)}: {result.status.value} in {took}")
    for index, (planned, report) in enumerate(zip(result.results, result.verifications)):
        if planned is None:
            print(f"  vehicle {index}: not planned")
            continue
        ends = "" if planned.goal is None else f", {planned.goal.distance:.2f} m from its goal"
        checked = "" if report is None else f", against the others: {'clear' if report.passed else 'rejects ' + ', '.join(report.failures)}"
        print(f"  vehicle {index}: {planned.status.value}{ends}{checked}")
    clearance = result.pair_clearance()
    if clearance is not None:
        print(f"certified clearance of every vehicle from the others and the obstacles: {clearance:.3f} m")
    if args.baseline:
        alone = independent(fleet, planner)
        reports = verify_fleet(fleet, alone)
        hit = sum(1 for r in reports if r is not None and "collision" in r.failures)
        print(
            f"baseline, each planned alone: {sum(r.verified for r in alone)} of {len(alone)} verified alone, {hit} run into another vehicle"
        )
    safe = True
    if args.period is not None:
        from fsto.replan import FleetReplanner, ReplanSettings

        replanner = FleetReplanner(PlannerSettings(goal_tolerance=args.goal_tolerance), ReplanSettings(args.period, args.duration))
        run = replanner.run(fleet, result.order, progress=Progress("cycles"))
        safe = run.safe
        print(f"closed loop every {args.period:g} s, order {list(run.order)}: {'safe' if safe else 'NOT SAFE'}")
        for index, (member, simulation) in enumerate(zip(fleet.vehicles, run.runs)):
            end = simulation.executed
            distance = math.hypot(end.x[-1] - member.goal.x, end.y[-1] - member.goal.y)
            bound = "" if simulation.certified_clearance is None else f", certified clearance {simulation.certified_clearance:.3f} m"
            plans = sum(c.executed == "plan" for c in simulation.cycles)
            print(f"  vehicle {index}: {plans} of {len(simulation.cycles)} cycles on a new plan, {distance:.2f} m from its goal{bound}")
    if args.output is not None:
        for index, planned in enumerate(result.results):
            if planned is not None:
                _save_result(planned, args.output / f"result-{index}.json", args.force)
        if _plotting_available():
            from fsto import plot

            plot.save_figure(plot.fleet_view(fleet, result), args.output / "fleet.png", overwrite=args.force)
            _wrote(args.output / "fleet.png")
            plot.animate_fleet(fleet, result, args.output / "fleet.gif", overwrite=args.force)
            _wrote(args.output / "fleet.gif")
    if result.status is FleetStatus.DEADLINE:
        return EXIT_DEADLINE
    if result.status is not FleetStatus.SUCCESS:
        return EXIT_FLEET_FAILED
    return EXIT_OK if safe else EXIT_UNSAFE


def _show(args: argparse.Namespace) -> int:
    from fsto import plot

    if (args.output is None) == (args.image is None):
        raise InvalidInputError("fsto show: give either --output DIR or --image FILE.png|FILE.gif")
    scenario = Scenario.load(args.scenario)
    result: PlanResult | Trajectory | None = None
    if args.result is not None:
        result = _load_motion(args.result)
        if isinstance(result, Trajectory):
            # A closed-loop run may last longer or shorter than one horizon: show all of it.
            scenario = replace(scenario, horizon=float(result.t[-1]))
    outputs = Outputs(args, args.scenario, args.result)
    if args.output is not None:
        # Every figure that applies, and the animation with --animate.
        names = plot.figure_names(motion=result is not None, controls=isinstance(result, PlanResult))
        outputs.folder(args.output, [*names, *(["animation.gif"] if args.animate else [])], "--image FILE.png|FILE.gif")
        _figures(scenario, result, args.output, args.force)
        if args.animate:
            plot.animate(scenario, result, args.output / "animation.gif", overwrite=args.force)
            _wrote(args.output / "animation.gif")
        return EXIT_OK
    image = outputs.file(args.image)
    if image.suffix.lower() not in (".png", ".gif"):
        raise InvalidInputError(f"--image: the name must end with .png (a picture) or .gif (an animation), got {shown(image.name)}")
    if image.suffix.lower() == ".gif":
        plot.animate(scenario, result, image, overwrite=args.force)
    else:
        figure = plot.plan_views(scenario, result) if result is not None else plot.obstacle_paths(scenario)
        plot.save_figure(figure, image, overwrite=args.force)
    _wrote(image)
    return EXIT_OK


def _argument(parse: Callable[[str], T], ok: Callable[[T], bool], expected: str) -> Callable[[str], T]:
    """An argparse type: ``parse`` the text, then refuse what ``ok`` rejects, saying what was expected."""

    def convert(text: str) -> T:
        try:
            value = parse(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected {expected}, got {text!r}") from None
        if not ok(value):
            raise argparse.ArgumentTypeError(f"expected {expected}, got {text!r}")
        return value

    return convert


_positive_int = _argument(int, lambda count: count >= 1, "a whole number >= 1")
_milliseconds = _argument(float, lambda ms: math.isfinite(ms) and 0 < ms <= 1e9, "a finite number of milliseconds > 0 (at most 1e9)")
_metres = _argument(float, lambda m: math.isfinite(m) and 0 <= m <= 1e6, "a finite number of metres from 0 to 1e6")


def _existing_file(text: str) -> Path:
    path = Path(text)
    if not path.is_file():
        raise argparse.ArgumentTypeError(f"no such file: {text!r}")
    return path


def _obstacle_counts(text: str) -> tuple[int, ...]:
    counts: list[int] = []
    try:
        for part in text.split(","):
            low, _, high = part.partition("-")
            counts.extend(range(int(low), int(high or low) + 1))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected counts like 1-10 or 1,5,10, got {shown(text)}") from None
    if not counts or min(counts) < 0:
        raise argparse.ArgumentTypeError(f"expected non-negative counts, got {shown(text)}")
    return tuple(counts)


def _bench(args: argparse.Namespace) -> int:
    from fsto import bench

    workers = args.workers or os.cpu_count() or 1
    pipeline = bench.Pipeline(
        "paper" if args.paper else "fsto", args.discs, args.terminal_safety, args.motion_scale, args.family, args.goal_tolerance
    )
    plan = bench.BenchPlan(args.cases, args.obstacles, args.seed, pipeline)
    default_results = Path(f"fsto-bench-{pipeline.label}-seed{args.seed}.jsonl")
    outputs = Outputs(args, args.against)
    table = args.table
    if args.output is not None:
        table = outputs.folder(args.output, ["table.md"], "--table FILE")[0]
        default_results = args.output / default_results
    results = args.results or default_results
    if args.against is not None and results.exists() and os.path.samefile(results, args.against):
        raise OutputError(results, "is the --against file of this command; use another --results file")
    if table is not None:
        Outputs(args, args.against, results).file(table)
    print(
        f"{len(plan.case_keys())} cases ({args.cases} per N_obs for N_obs in {list(args.obstacles)}), "
        f"{workers} workers ({args.executor}); records in {results}",
        file=sys.stderr,
    )
    began = time.perf_counter()
    records = bench.run(plan, results, workers=workers, executor=args.executor, scheduler=args.scheduler, progress=Progress())
    text = bench.render(bench.summarize(records), bench.machine_description(workers) + f", {pipeline.label} pipeline", pipeline.family)
    if args.against is not None:
        text += "\n" + bench.compare(records, bench.read_results(args.against))
    print(text)
    if table is not None:
        output.write_text(table, text, overwrite=args.force)
        _wrote(table)
    print(f"done in {time.perf_counter() - began:.1f} s", file=sys.stderr)
    return EXIT_OK


def parser() -> argparse.ArgumentParser:
    root = argparse.ArgumentParser(
        prog="fsto",
        description="First search, then optimize: trajectory planning for a car-like AGV among moving obstacles.",
        epilog=EXIT_HELP,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    root.add_argument("--debug", action="store_true", help="show tracebacks")
    # --debug after the subcommand too; SUPPRESS leaves the root's value where it is not given.
    common = argparse.ArgumentParser(add_help=False)
    common.add_argument("--debug", action="store_true", default=argparse.SUPPRESS, help="show tracebacks")
    common.add_argument("--force", action="store_true", help="replace existing output files (never an input)")
    root.add_argument("--version", action="version", version=f"fsto {__version__}")
    commands = root.add_subparsers(dest="command", required=True)

    def command(name: str, help: str) -> argparse.ArgumentParser:
        return commands.add_parser(
            name, parents=[common], help=help, epilog=EXIT_HELP, formatter_class=argparse.RawDescriptionHelpFormatter
        )

    demo = command("demo", "plan the paper's Section V.A example, or a warehouse")
    demo.add_argument(
        "--scene",
        choices=("paper", "warehouse"),
        default="paper",
        help="paper: Section V.A's 40 m x 10 m example; warehouse: shelves, walls and movers (default paper)",
    )
    demo.add_argument("--seed", type=int, default=0, help="seed of the draw (default 0)")
    demo.add_argument("--obstacles", type=int, default=None, help="number of moving obstacles (default 3; 10 in the warehouse)")
    demo.add_argument("--output", type=Path, default=None, metavar="DIR", help="folder for scenario.json, result.json and the figures")
    plan = command("plan", "plan a scenario file")
    for planning in (demo, plan):
        planning.add_argument(
            "--goal-tolerance",
            type=_metres,
            metavar="METRES",
            help="a verified plan that ends farther from the goal is goal_not_reached (exit 10); default: success without arrival",
        )
    demo.set_defaults(run=_demo)

    plan.add_argument("scenario", type=Path, help="an fsto.scenario/2 (or /1) JSON file")
    plan.add_argument("--output", type=Path, metavar="DIR", help="folder for result.json (fsto.result/2) and the figures")
    plan.add_argument("--result", type=Path, metavar="FILE", help="write the fsto.result/2 JSON to this file")
    plan.add_argument("--plot", type=Path, metavar="FILE", help="draw the plan to this file (FILE.png), or animate it (FILE.gif)")
    plan.add_argument("--solver", choices=SOLVERS, help="NLP solver (default riccati; ipopt with --paper)")
    plan.add_argument(
        "--init", choices=["search", "straight"], default="search", help="warm start: Stage 1 path (default) or the straight line"
    )
    plan.add_argument("--paper", action="store_true", help="the formulation exactly as published (node-only collision checks)")
    plan.add_argument("--json", action="store_true", help="print the result JSON instead of a summary")
    plan.add_argument("--budget-ms", type=_milliseconds, help="time budget of the plan in ms (solvers are built before it starts)")
    plan.add_argument(
        "--terminal-safety",
        type=float,
        default=0.0,
        metavar="SECONDS",
        help="keep clear of the obstacles' predicted motion for this long after t_f, braking (default 0, off)",
    )
    plan.set_defaults(run=_plan)

    show = command("show", "draw a scenario and, if given, a result")
    show.add_argument("scenario", type=Path)
    show.add_argument("result", type=Path, nargs="?")
    show.add_argument(
        "--output", type=Path, metavar="DIR", help="folder for every figure that applies (obstacles, occupancy, plan, profiles)"
    )
    show.add_argument("--animate", action="store_true", help="with --output: animation.gif too")
    show.add_argument("--image", type=Path, metavar="FILE", help="FILE.png for a picture, FILE.gif for an animation")
    show.set_defaults(run=_show)

    simulate = command("simulate", "replan every period in closed loop while the obstacles move (receding horizon)")
    simulate.add_argument("scenario", type=Path, help="an fsto.scenario/2 (or /1) JSON file")
    simulate.add_argument(
        "--period", type=float, default=1.0, help="seconds executed between replans (default 1.0; a whole number of NLP elements)"
    )
    simulate.add_argument("--duration", type=float, help="seconds simulated (default: the scenario's horizon)")
    simulate.add_argument(
        "--noise",
        type=float,
        default=0.0,
        metavar="SIGMA",
        help="prediction error: each cycle, each obstacle's predicted path drifts at a normal velocity of SIGMA m/s per axis",
    )
    simulate.add_argument("--seed", type=int, default=0, help="seed of the prediction noise (default 0)")
    simulate.add_argument(
        "--terminal-safety", type=float, default=0.0, metavar="SECONDS", help="terminal safety window of each plan (default 0, off)"
    )
    simulate.add_argument("--budget-ms", type=_milliseconds, help="time budget of each replan in ms")
    simulate.add_argument("--output", type=Path, metavar="DIR", help="folder for simulation.json (executed motion, every cycle and plan)")
    simulate.set_defaults(run=_simulate)

    fleet = command("fleet", "plan a fleet of AGVs (fsto.fleet/1) in priority order, each verified against the others")
    fleet.add_argument("fleet", type=Path, help="an fsto.fleet/1 JSON file")
    fleet.add_argument("--baseline", action="store_true", help="also plan each vehicle alone and count those that run into another")
    fleet.add_argument("--budget-ms", type=_milliseconds, help="time budget of the whole fleet in ms")
    fleet.add_argument("--goal-tolerance", type=float, default=None, metavar="M", help="judge each plan's arrival within M metres")
    fleet.add_argument("--output", type=Path, metavar="DIR", help="folder for result-<i>.json per vehicle, fleet.png and fleet.gif")
    fleet.add_argument(
        "--period",
        type=float,
        metavar="S",
        help="then run the fleet in closed loop, replanning every S seconds",
    )
    fleet.add_argument("--duration", type=float, metavar="S", help="seconds of the closed loop (default: the horizon)")
    fleet.set_defaults(run=_fleet)

    bench = command("bench", "reproduce the paper's Table II (FSTO and the straight-line competitor)")
    bench.add_argument("--cases", type=_positive_int, default=5000, help="cases per N_obs (default 5000, as in the paper)")
    bench.add_argument("--obstacles", type=_obstacle_counts, default=tuple(range(1, 11)), help="N_obs values, e.g. 1-10 or 1,5,10")
    bench.add_argument("--seed", type=int, default=0, help="first case seed; case i uses seed + i")
    bench.add_argument("--workers", type=int, default=0, help="worker processes (default: one per core)")
    bench.add_argument("--executor", choices=["process", "dask"], default="process")
    bench.add_argument("--scheduler", help="dask scheduler address (tcp://host:port); default a local cluster")
    bench.add_argument(
        "--results",
        type=Path,
        metavar="FILE",
        help="JSON-lines file of per-case records, appended to and resumed from (locked while a bench runs)",
    )
    bench.add_argument("--output", type=Path, metavar="DIR", help="folder for table.md and, without --results, the records")
    bench.add_argument("--table", type=Path, metavar="FILE", help="write the table (Markdown) to this file")
    bench.add_argument(
        "--family",
        choices=sorted(FAMILIES),
        default="table2",
        help="the seeded cases: Table II's (default), goals in any direction, or a 100 m x 40 m map over 120 s",
    )
    bench.add_argument(
        "--goal-tolerance", type=_metres, metavar="METRES", help="count the verified plans that end within this distance of the goal"
    )
    bench.add_argument("--paper", action="store_true", help="run the paper's formulation (PlannerSettings.paper) instead of fsto's")
    bench.add_argument(
        "--discs",
        type=int,
        default=None,
        help="footprint discs of the vehicle (Vehicle.discs; default: the family's, 1, the covering circle, but 3 in the warehouse)",
    )
    bench.add_argument(
        "--terminal-safety",
        type=float,
        default=0.0,
        metavar="SECONDS",
        help="terminal safety window (OcpSettings.terminal_safety; default 0, off)",
    )
    bench.add_argument(
        "--motion-scale",
        type=float,
        default=1.0,
        metavar="K",
        help="obstacles take K horizons to travel their curves (default 1, the paper's: all stop at t_f)",
    )
    bench.add_argument(
        "--against",
        type=_existing_file,
        metavar="RESULTS",
        help="another run's records: add a table of success and cost differences on the same cases",
    )
    bench.set_defaults(run=_bench)
    return root


def main(argv: list[str] | None = None) -> int:
    args = parser().parse_args(argv)
    try:
        code: int = args.run(args)
        return code
    except KeyboardInterrupt:
        if args.debug:
            raise
        print("fsto: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED
    except OutputError as err:
        if args.debug:
            raise
        print(f"fsto: error: {err}", file=sys.stderr)
        return EXIT_OUTPUT
    except (FstoError, ValueError, OSError) as err:
        if args.debug:
            raise
        print(f"fsto: error: {err}", file=sys.stderr)
        return EXIT_BAD_INPUT


if __name__ == "__main__":
    sys.exit(main())
