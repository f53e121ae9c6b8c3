"""How the plan time grows: with the obstacles, the horizon, the elements and the map's area.

    python benches/scale.py [--seeds 8] [--plot docs/scale.png]

Each sweep varies one size of the big scene (:func:`fsto.scenarios.big_scene_case`: 100 m x
40 m, 120 s, N_obs = 10, NE = 80) and keeps the others. Every point plans the same seeds after
:meth:`fsto.Planner.prepare` built its solvers and one untimed plan warmed it up, so that no
build and no first call is timed; it reports the plan's wall time (median, p90), Stage 1's and
Stage 2's medians, the median of the rest of ``plan()`` (the warm start, the reach proof, the
verifier, the bookkeeping), Stage 2's median iterations and the verified share. The map sweep
scales both sides and the horizon with the width (1.2 s per metre, as in the big scene), so that
the vehicle can cross the map at every size.
"""

from __future__ import annotations

import argparse
import resource
import time
from dataclasses import replace
from typing import Any

import numpy as np

from fsto import OcpSettings, Planner, PlannerSettings
from fsto.scenarios import big_scene_case

SWEEPS: dict[str, list[int]] = {
    "obstacles": [1, 10, 25, 50, 100, 200],
    "horizon_s": [40, 120, 300, 600],
    "elements": [80, 160, 240, 400],
    "map_width_m": [40, 100, 200, 400],
}


def point(sweep: str, value: int, seeds: int) -> dict[str, Any]:
    n, horizon, elements, width = 10, 120.0, 80, 100.0
    if sweep == "obstacles":
        n = value
    elif sweep == "horizon_s":
        horizon = float(value)
    elif sweep == "elements":
        elements = value
    else:
        width, horizon = float(value), 1.2 * value
    settings = PlannerSettings(ocp=replace(OcpSettings(), elements=elements))
    # The planner of the sweep's discretization (more elements on the long horizons).
    first = big_scene_case(n, 0, width=width, height=0.4 * width, horizon=horizon)
    planner = Planner(settings).planner_for(first)
    planner.prepare([n])
    # One untimed plan first: the process's and the planner's first plan pays for warming up
    # (allocations, caches) what no later plan does.
    planner.plan(first)
    rows = []
    for seed in range(seeds):
        scenario = big_scene_case(n, seed, width=width, height=0.4 * width, horizon=horizon)
        began = time.perf_counter()
        result = planner.plan(scenario)
        wall = time.perf_counter() - began
        rows.append((wall, result.stage1.time_s, result.stage2.time_s, result.stage2.iterations, result.verified))
    walls = np.array([r[0] for r in rows]) * 1e3
    stage1 = np.array([r[1] for r in rows]) * 1e3
    stage2 = np.array([r[2] for r in rows]) * 1e3
    return {
        "sweep": sweep,
        "value": value,
        "median": float(np.median(walls)),
        "p90": float(np.percentile(walls, 90)),
        "stage1": float(np.median(stage1)),
        "stage2": float(np.median(stage2)),
        "rest": float(np.median(walls - stage1 - stage2)),
        "iterations": float(np.median([r[3] for r in rows])),
        "verified": float(np.mean([r[4] for r in rows])),
    }


def plot(points: list[dict[str, Any]], path: str) -> None:
    import matplotlib
    import matplotlib.ticker

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    figure, axes = plt.subplots(1, len(SWEEPS), figsize=(4 * len(SWEEPS), 3.6), constrained_layout=True)
    labels = {"obstacles": "N_obs", "horizon_s": "horizon (s)", "elements": "NE (elements)", "map_width_m": "map width (m; height 0.4x)"}
    for axis, sweep in zip(axes, SWEEPS):
        mine = [p for p in points if p["sweep"] == sweep]
        x = [p["value"] for p in mine]
        axis.plot(x, [p["median"] for p in mine], "o-", color="black", label="plan median")
        axis.plot(x, [p["p90"] for p in mine], "o--", color="grey", label="plan p90")
        axis.plot(x, [p["stage1"] for p in mine], "s-", color="tab:blue", label="Stage 1 median")
        axis.plot(x, [p["stage2"] for p in mine], "^-", color="tab:orange", label="Stage 2 median")
        axis.plot(x, [p["rest"] for p in mine], "v-", color="tab:green", label="rest of plan() median")
        axis.set_xlabel(labels[sweep])
        axis.set_ylabel("wall ms")
        axis.set_xscale("log")
        axis.set_yscale("log")
        axis.set_xticks(x, [str(v) for v in x])
        axis.xaxis.set_minor_formatter(matplotlib.ticker.NullFormatter())
        axis.grid(True, which="both", alpha=0.3)
    axes[0].legend(fontsize=8)
    figure.suptitle("Plan time on the big scene (100 m x 40 m, 120 s, N_obs 10, NE 80), one size varied at a time")
    figure.savefig(path, dpi=100)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--seeds", type=int, default=8)
    parser.add_argument("--plot", help="write the figure to this PNG")
    args = parser.parse_args()
    points = []
    print(f"big scene, seeds 0..{args.seeds - 1} per point; wall ms\n")
    print("| sweep | value | plan median | plan p90 | Stage 1 median | Stage 2 median | rest median | iterations median | verified |")
    print("|---|---|---|---|---|---|---|---|---|")
    for sweep, values in SWEEPS.items():
        for value in values:
            p = point(sweep, value, args.seeds)
            points.append(p)
            print(
                f"| {sweep} | {value} | {p['median']:.1f} | {p['p90']:.1f} | {p['stage1']:.1f} | {p['stage2']:.1f} | "
                f"{p['rest']:.1f} | {p['iterations']:.0f} | {100 * p['verified']:.0f} % |",
                flush=True,
            )
    print(f"\npeak resident set of the run: {resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024:.0f} MB")
    if args.plot:
        plot(points, args.plot)
        print(f"wrote {args.plot}")


if __name__ == "__main__":
    main()
