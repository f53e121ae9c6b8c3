"""How tight the verifier's certified clearance is, and that it is never above the truth, on
adversarial motions: Béziers that stop before the horizon, waypoints that turn sharply, obstacles
faster than the vehicle, and long horizons whose samples widen.

    python benches/certificate.py [--cases 2000] [--seed 0]

Each case drives the paper's vehicle (1 to 3 footprint discs) under random controls within its
bounds for 1 to 40 s past 1 to 3 obstacles; the truth is the least clearance of the same motion
sampled every millisecond (fsto.motion, which the tests hold to a brute-force RK4). Prints the
certified clearance less the truth (never positive: the certificate is a lower bound) at the
default sampling (0.1 s apart, 0.02 s where that does not clear the plan), at 0.02 s alone, and
with at most 50 samples.
"""

from __future__ import annotations

import argparse

import numpy as np

from fsto import Bezier, ConstantVelocity, MapBounds, Obstacle, Scenario, State, Vehicle, Waypoints, verify
from fsto.discretization import rollout
from fsto.model import FloatArray
from fsto.motion import replay, sample_times
from fsto.verify import Tolerances


def obstacle(rng: np.random.Generator, horizon: float) -> Obstacle:
    radius = rng.uniform(0.1, 1.5)
    kind = rng.integers(3)
    if kind == 0:
        points = rng.uniform(-8, 8, size=(rng.integers(2, 6), 2))
        return Obstacle(radius, Bezier(points, rng.uniform(0.2, 1.5) * horizon))
    if kind == 1:
        count = int(rng.integers(2, 7))
        times = np.linspace(0.0, horizon, count) + np.concatenate([[0.0], rng.uniform(-0.3, 0.3, count - 2) * horizon / count, [0.0]])
        places = rng.uniform(-8, 8, size=(count, 2))
        return Obstacle(radius, Waypoints(np.sort(times), places[:, 0], places[:, 1]))
    return Obstacle(radius, ConstantVelocity(tuple(rng.uniform(-8, 8, 2)), tuple(rng.uniform(-6, 6, 2))))


def case(rng: np.random.Generator) -> tuple[Scenario, FloatArray, FloatArray, FloatArray]:
    horizon = float(rng.choice([1.0, 4.0, 10.0, 40.0]))
    elements = int(rng.integers(2, 41))
    vehicle = Vehicle(discs=int(rng.integers(1, 4)))
    h = horizon / elements
    v, phi = rng.uniform(-1, 1), rng.uniform(-0.35, 0.35)
    start = np.array([*rng.uniform(-8, 8, 2), rng.uniform(-3.2, 3.2), v, phi])
    controls = []
    for _ in range(elements):
        a = float(np.clip(rng.uniform(-1, 1), (-vehicle.v_max - v) / h, (vehicle.v_max - v) / h))
        omega = float(np.clip(rng.uniform(-0.3, 0.3), (-vehicle.phi_max - phi) / h, (vehicle.phi_max - phi) / h))
        controls.append((a, omega))
        v, phi = v + h * a, phi + h * omega
    control_array = np.array(controls)
    state = State(*start, control_array[0, 0], control_array[0, 1])
    obstacles = tuple(obstacle(rng, horizon) for _ in range(int(rng.integers(1, 4))))
    # The end speed and steering, within their bounds up to rounding: the goal only has to be valid.
    goal = State(0, 0, v=float(np.clip(v, -vehicle.v_max, vehicle.v_max)), phi=float(np.clip(phi, -vehicle.phi_max, vehicle.phi_max)))
    scenario = Scenario(MapBounds(-60, 60, -60, 60), horizon, state, goal, obstacles, vehicle)
    t = np.linspace(0.0, horizon, elements + 1)
    return scenario, t, rollout(start, control_array, h, vehicle.wheelbase, "rk4", 64), control_array


def truth(scenario: Scenario, t: FloatArray, states: FloatArray, controls: FloatArray) -> float:
    times = sample_times(t, 1e-3)
    motion = replay(t, states[0], controls, scenario.vehicle.wheelbase, times)
    positions = scenario.obstacle_positions(times)
    offsets, radius = scenario.vehicle.footprint()
    least = np.inf
    for offset in offsets:
        cx, cy = motion[:, 0] + offset * np.cos(motion[:, 2]), motion[:, 1] + offset * np.sin(motion[:, 2])
        for o, p in zip(scenario.obstacles, positions):
            least = min(least, float((np.hypot(cx - p[:, 0], cy - p[:, 1]) - radius - o.radius).min()))
    return least


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--cases", type=int, default=2000)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    rng = np.random.default_rng(args.seed)
    samplings = {"default": Tolerances(), "0.02 s alone": Tolerances(first_step=0.02), "50 samples": Tolerances(max_samples=50)}
    gaps: dict[str, list[float]] = {name: [] for name in samplings}
    for _ in range(args.cases):
        scenario, t, states, controls = case(rng)
        true = truth(scenario, t, states, controls)
        for name, tolerances in samplings.items():
            certified = verify(scenario, t, states, controls, tolerances=tolerances).certified_clearance
            assert certified is not None
            gaps[name].append(certified - true)
    for name, values in gaps.items():
        gap = np.array(values)
        print(
            f"{name}: {len(gap)} cases, certified - dense minimum: max {gap.max():+.2e} m (must be <= 0), "
            f"median {np.median(gap):+.2e} m, p1 {np.percentile(gap, 1):+.2e} m, min {gap.min():+.2e} m"
        )


if __name__ == "__main__":
    main()
