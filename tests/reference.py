"""A pure-Python reference of Stage 1, written for clarity, used as an oracle for the Rust core.

Rasterization tests each node against each piece of the obstacle's swept disc family with its
own closed-form distance (not the row-interval scan of the Rust code); the search is a textbook
A* with `heapq` and dictionaries, with the same cost and heuristic as documented in
`rust/src/search.rs`, or with the plain distance heuristic when `informed=False`.
"""

from __future__ import annotations

import heapq
import itertools
import math
from dataclasses import dataclass

import numpy as np

SLACK = 1e-9


@dataclass(frozen=True)
class Axis:
    min: float
    step: float
    count: int

    @staticmethod
    def of(lo: float, hi: float, resolution: float) -> Axis:
        intervals = max(1, math.ceil((hi - lo) / resolution - 1e-9))
        return Axis(lo, (hi - lo) / intervals, intervals + 1)

    def coord(self, index: int) -> float:
        return self.min + index * self.step


@dataclass(frozen=True)
class RefGrid:
    x: Axis
    y: Axis
    t: Axis

    @staticmethod
    def of(x_min: float, x_max: float, y_min: float, y_max: float, horizon: float, dx: float, dy: float, dt: float) -> RefGrid:
        return RefGrid(Axis.of(x_min, x_max, dx), Axis.of(y_min, y_max, dy), Axis.of(0.0, horizon, dt))


def position(times: list[float], xs: list[float], ys: list[float], t: float) -> tuple[float, float]:
    """Piecewise-linear position, held before the first and after the last sample."""
    if t <= times[0]:
        return xs[0], ys[0]
    if t >= times[-1]:
        return xs[-1], ys[-1]
    for n in range(len(times) - 1):
        if times[n] <= t < times[n + 1]:
            w = (t - times[n]) / (times[n + 1] - times[n])
            return xs[n] + w * (xs[n + 1] - xs[n]), ys[n] + w * (ys[n + 1] - ys[n])
    raise AssertionError("unreachable")


def hull_gap(p: tuple[float, float], c0: tuple[float, float], r0: float, c1: tuple[float, float], r1: float) -> float:
    """min over s in [0, 1] of |p - c(s)| - r(s) for centre and radius linear in s."""
    qx, qy = p[0] - c0[0], p[1] - c0[1]
    dx, dy = c1[0] - c0[0], c1[1] - c0[1]
    dr = r1 - r0

    def gap(s: float) -> float:
        return math.hypot(qx - s * dx, qy - s * dy) - (r0 + s * dr)

    candidates = [0.0, 1.0]
    length_sq = dx * dx + dy * dy
    if length_sq > dr * dr:
        length = math.sqrt(length_sq)
        along = (qx * dx + qy * dy) / length_sq
        height = abs(qx * dy - qy * dx) / length
        stationary = along + dr * height / math.sqrt(length_sq - dr * dr) / length
        candidates.append(min(1.0, max(0.0, stationary)))
    return min(gap(s) for s in candidates)


def rasterize(
    grid: RefGrid,
    times: list[float],
    obstacle_x: list[list[float]],
    obstacle_y: list[list[float]],
    radii: list[float],
    ego_radius: float,
    ego_offset: float,
    reach: float,
    mode: str,
) -> np.ndarray:
    occupied = np.zeros((grid.t.count, grid.y.count, grid.x.count), dtype=bool)
    dt, horizon = grid.t.step, grid.t.coord(grid.t.count - 1)
    for k in range(grid.t.count):
        t_k = grid.t.coord(k)
        if mode == "point":
            moments = [(t_k, 0.0)]
        else:
            start, end = max(0.0, t_k - dt / 2), min(horizon, t_k + dt / 2)
            inner = [s for s in times if start < s < end and s != t_k]
            moments = [(s, reach * abs(s - t_k) / dt) for s in sorted({start, t_k, end, *inner})]
        for xs, ys, r in zip(obstacle_x, obstacle_y, radii):
            discs = [(position(times, xs, ys, s), ego_radius + ego_offset + r + extra) for s, extra in moments]
            pieces = list(itertools.pairwise(discs)) or [(discs[0], discs[0])]
            for (c0, r0), (c1, r1) in pieces:
                x_lo, x_hi = min(c0[0] - r0, c1[0] - r1), max(c0[0] + r0, c1[0] + r1)
                y_lo, y_hi = min(c0[1] - r0, c1[1] - r1), max(c0[1] + r0, c1[1] + r1)
                for j in range(grid.y.count):
                    y = grid.y.coord(j)
                    if not y_lo - 1e-6 <= y <= y_hi + 1e-6:
                        continue
                    for i in range(grid.x.count):
                        x = grid.x.coord(i)
                        if x_lo - 1e-6 <= x <= x_hi + 1e-6 and hull_gap((x, y), c0, r0, c1, r1) <= SLACK:
                            occupied[k, j, i] = True
    return occupied


@dataclass(frozen=True)
class RefPath:
    found: bool
    cost: float
    nodes: list[tuple[int, int, int]]
    deepest_layer: int


def search(
    grid: RefGrid,
    occupied: np.ndarray,
    moves: list[tuple[int, int]],
    start: tuple[float, float],
    goal: tuple[float, float],
    goal_weight: float,
    informed: bool = True,
    start_layer: int = 0,
) -> RefPath:
    """A* from the node nearest to `start`, after waiting there until `start_layer`, to any node
    of the last layer."""
    nx, ny, nt = grid.x.count, grid.y.count, grid.t.count
    i0 = math.floor((start[0] - grid.x.min) / grid.x.step + 0.5)
    j0 = math.floor((start[1] - grid.y.min) / grid.y.step + 0.5)
    near, far = min(1.0, goal_weight), max(0.0, goal_weight - 1.0)
    x_max, y_max = grid.x.coord(nx - 1), grid.y.coord(ny - 1)
    lo_i, hi_i = min(m[0] for m in moves), max(m[0] for m in moves)
    lo_j, hi_j = min(m[1] for m in moves), max(m[1] for m in moves)

    def heuristic(i: int, j: int, k: int) -> float:
        x, y = grid.x.coord(i), grid.y.coord(j)
        direct = math.hypot(goal[0] - x, goal[1] - y)
        left = nt - 1 - k
        if not informed:
            return near * direct if left else goal_weight * direct
        if far == 0.0:
            return near * direct
        bx = (max(grid.x.min, x + left * lo_i * grid.x.step), min(x_max, x + left * hi_i * grid.x.step))
        by = (max(grid.y.min, y + left * lo_j * grid.y.step), min(y_max, y + left * hi_j * grid.y.step))
        ex = max(bx[0] - goal[0], goal[0] - bx[1], 0.0)
        ey = max(by[0] - goal[1], goal[1] - by[1], 0.0)
        return near * direct + far * math.hypot(ex, ey)

    def length(m: tuple[int, int]) -> float:
        return math.hypot(m[0] * grid.x.step, m[1] * grid.y.step)

    start_node = (i0, j0, start_layer)
    g = {start_node: 0.0}
    parent: dict[tuple[int, int, int], tuple[int, int, int]] = {(i0, j0, k + 1): (i0, j0, k) for k in range(start_layer)}
    closed: set[tuple[int, int, int]] = set()
    open_list = [(heuristic(*start_node), start_node)]
    deepest = start_layer
    while open_list:
        f, node = heapq.heappop(open_list)
        if node in closed:
            continue
        closed.add(node)
        i, j, k = node
        deepest = max(deepest, k)
        if k == nt - 1:
            # Dijkstra-like searches without the terminal term in h finish on the terminal cost.
            path = [node]
            while path[-1] in parent:
                path.append(parent[path[-1]])
            return RefPath(True, f, path[::-1], deepest)
        for m in moves:
            ni, nj = i + m[0], j + m[1]
            if not (0 <= ni < nx and 0 <= nj < ny) or occupied[k + 1, nj, ni]:
                continue
            nxt = (ni, nj, k + 1)
            if nxt in closed:
                continue
            cost = g[node] + length(m)
            if nxt not in g or cost < g[nxt]:
                g[nxt] = cost
                parent[nxt] = node
                heapq.heappush(open_list, (cost + heuristic(ni, nj, k + 1), nxt))
    return RefPath(False, math.inf, [], deepest)
