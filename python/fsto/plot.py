"""The paper's figures from any scenario and result, with matplotlib (``pip install matplotlib pillow``,
or the ``plot`` extra of a source install: ``pip install ".[plot]"``).

Every function draws on a new figure and returns it, so that callers save, show or close it:

- :func:`obstacle_paths`: obstacle trajectories in the plane, time by colour (Fig. 2);
- :func:`occupancy_views`: the continuous swept obstacles and the grid abstraction in x-y-t (Fig. 3);
- :func:`plan_views`: rough and optimized trajectories in x-y-t and in the plane, with the footprint
  and covering circle at a few instants (Figs. 4-5);
- :func:`profiles`: v, phi, a, omega over time with their bounds;
- :func:`animate`: the AGV and the obstacles moving, written as a GIF.

:func:`save_figure`, :func:`save_figures` and :func:`animate` write atomically (:mod:`fsto.output`).
"""

from __future__ import annotations

import os
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING, Any, cast

import numpy as np

from fsto import output
from fsto.errors import FstoError
from fsto.model import FloatArray, Scenario, Vehicle
from fsto.result import PlanResult, Trajectory
from fsto.rough import SearchSettings, occupancy_of

if TYPE_CHECKING:
    from matplotlib.figure import Figure

    from fsto.fleet import Fleet, FleetResult


class PlottingUnavailableError(FstoError):
    """matplotlib (or Pillow, for GIFs) is not installed."""


def _pyplot() -> Any:
    try:
        import matplotlib.pyplot as plt
    except ImportError:
        raise PlottingUnavailableError("plotting needs matplotlib: pip install matplotlib pillow") from None
    return plt


TIME_MAP = "viridis"
# Text on the map: dark, with a white outline, readable over any colour.
OUTLINED: dict[str, Any] = {"color": "0.1", "fontsize": 7}


def _outlined() -> list[Any]:
    from matplotlib import patheffects

    return [patheffects.withStroke(linewidth=2.5, foreground="white")]


def _figure_size(scenario: Scenario, width: float, extra_height: float) -> tuple[float, float]:
    """A figure ``width`` inches wide whose map keeps its aspect (clipped to a sensible range)."""
    bounds = scenario.map
    aspect = (bounds.y_max - bounds.y_min) / (bounds.x_max - bounds.x_min)
    return width, float(np.clip(width * aspect, 2.0, 9.0)) + extra_height


def _is_static(obstacle: Any) -> bool:
    return bool(obstacle.trajectory.speed_bound() == 0.0)


def _legend_below(ax: Any, columns: int = 5) -> None:
    """The legend under the axes, where it covers nothing of the map."""
    ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.16), ncol=columns, fontsize=8, frameon=False)


DENSE = 400


def _times(scenario: Scenario, count: int = DENSE) -> FloatArray:
    return np.linspace(0.0, scenario.horizon, count)


def _static_geometry(ax: Any, scenario: Scenario) -> None:
    """The maps' images (occupied cells dark; a turned map as its boxes) and the polygons."""
    plt = _pyplot()
    for index, grid in enumerate(scenario.static.maps):
        label = "map image (occupied cells)" if index == 0 else None
        if grid.origin[2] == 0.0:
            x0, x1, y0, y1 = grid.extent()
            ax.imshow(
                np.where(grid.occupied, 0.35, np.nan), extent=(x0, x1, y0, y1), cmap="gray", vmin=0.0, vmax=1.0,
                interpolation="nearest", zorder=1, origin="upper",
            )  # fmt: skip
            ax.add_patch(plt.Rectangle((0, 0), 0, 0, color="0.35", label=label))
        else:
            for number, corners in enumerate(grid.corners()):
                ax.add_patch(plt.Polygon(corners, color="0.35", zorder=1, label=label if number == 0 else None))
    for number, piece in enumerate(scenario.static.polygons):
        label = "polygons (shelves, walls)" if number == 0 else None
        ax.add_patch(plt.Polygon(piece.vertices, facecolor="tan", edgecolor="saddlebrown", lw=0.8, zorder=1, label=label))


def _frame_map(ax: Any, scenario: Scenario, ends: bool = True) -> None:
    """The map's rectangle, limits and static geometry, with the scenario's start and goal (``ends``)."""
    bounds = scenario.map
    ax.add_patch(
        _pyplot().Rectangle(
            (bounds.x_min, bounds.y_min), bounds.x_max - bounds.x_min, bounds.y_max - bounds.y_min, fill=False, lw=1.0, color="0.3"
        )
    )
    _static_geometry(ax, scenario)
    if ends:
        ax.plot(scenario.start.x, scenario.start.y, "o", color="tab:green", label="start")
        ax.plot(scenario.goal.x, scenario.goal.y, "*", color="tab:red", ms=12, label="goal")
    margin = 0.05 * max(bounds.x_max - bounds.x_min, bounds.y_max - bounds.y_min)
    ax.set_xlim(bounds.x_min - margin, bounds.x_max + margin)
    ax.set_ylim(bounds.y_min - margin, bounds.y_max + margin)
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")


def obstacle_paths(scenario: Scenario) -> Figure:
    """Fig. 2: where each obstacle's centre goes over [0, t_f], coloured by time, with its circle
    at t = 0."""
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=_figure_size(scenario, 10, 1.2), layout="constrained")
    _frame_map(ax, scenario)
    times = _times(scenario)
    static_drawn = False
    for index, (obstacle, points) in enumerate(zip(scenario.obstacles, scenario.obstacle_positions(times))):
        if _is_static(obstacle):
            ax.add_patch(
                plt.Circle(
                    points[0], obstacle.radius, color="0.55", alpha=0.6, hatch="//", label=None if static_drawn else "static obstacle"
                )
            )
            static_drawn = True
        else:
            ax.scatter(points[:, 0], points[:, 1], c=times, cmap=TIME_MAP, s=4, vmin=0.0, vmax=scenario.horizon)
            ax.add_patch(plt.Circle(points[0], obstacle.radius, fill=False, color="0.2", lw=0.8))
        ax.annotate(str(index), points[0], ha="center", va="center", path_effects=_outlined(), **OUTLINED)
    _time_bar(fig, ax, scenario)
    ax.set_title(f"{len(scenario.obstacles)} obstacles over [0, {scenario.horizon:g}] s: each centre's path, its circle at t = 0")
    _legend_below(ax)
    return cast("Figure", fig)


def _time_bar(fig: Any, ax: Any, scenario: Scenario) -> None:
    """A colour bar of time, 0 to t_f, in the colours the figure uses for time."""
    from matplotlib.cm import ScalarMappable
    from matplotlib.colors import Normalize

    fig.colorbar(ScalarMappable(Normalize(0.0, scenario.horizon), TIME_MAP), ax=ax, label="t (s)", shrink=0.8)


def _tube(ax: Any, centre: FloatArray, times: FloatArray, radius: float, colour: str, alpha: float) -> None:
    angles = np.linspace(0.0, 2 * np.pi, 24)
    x = centre[:, 0, None] + radius * np.cos(angles)
    y = centre[:, 1, None] + radius * np.sin(angles)
    t = np.broadcast_to(times[:, None], x.shape)
    ax.plot_surface(x, y, t, color=colour, alpha=alpha, linewidth=0, shade=True)


def _xyt_axes(ax: Any, scenario: Scenario) -> None:
    bounds = scenario.map
    ax.set_xlim(bounds.x_min, bounds.x_max)
    ax.set_ylim(bounds.y_min, bounds.y_max)
    ax.set_zlim(0.0, scenario.horizon)
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_zlabel("t (s)")
    ax.set_box_aspect((bounds.x_max - bounds.x_min, bounds.y_max - bounds.y_min, 0.5 * (bounds.x_max - bounds.x_min)))
    ax.yaxis.set_major_locator(_pyplot().MaxNLocator(3))
    ax.view_init(elev=22, azim=-68)


def _obstacle_tubes(ax: Any, scenario: Scenario) -> None:
    times = _times(scenario, 81)
    for obstacle, points in zip(scenario.obstacles, scenario.obstacle_positions(times)):
        _tube(ax, points, times, obstacle.radius, "tab:orange", 0.45)


def occupancy_views(scenario: Scenario, settings: SearchSettings | None = None) -> Figure:
    """Fig. 3: (a) the obstacles as tubes in x-y-t, (b) the grid nodes Stage 1 treats as occupied
    (the swept, inflated abstraction the search runs on)."""
    plt = _pyplot()
    fig = plt.figure(figsize=(13, 5), layout="constrained")
    continuous = fig.add_subplot(1, 2, 1, projection="3d")
    _obstacle_tubes(continuous, scenario)
    _xyt_axes(continuous, scenario)
    continuous.set_title("(a) continuous x-y-t space")
    grid_ax = fig.add_subplot(1, 2, 2, projection="3d")
    occupancy = occupancy_of(scenario, settings or SearchSettings())
    occupied = occupancy.to_numpy()  # [k, j, i]
    k, j, i = np.nonzero(occupied)
    grid = occupancy.grid
    xs, ys, ts = grid.xs(), grid.ys(), grid.ts()
    grid_ax.scatter(xs[i], ys[j], ts[k], c=ts[k], cmap=TIME_MAP, marker="s", s=6, alpha=0.6, depthshade=False)
    _xyt_axes(grid_ax, scenario)
    grid_ax.set_title(f"(b) {grid.nx} x {grid.ny} x {grid.nt} grid: {len(k)} occupied nodes")
    return cast("Figure", fig)


def _footprint(vehicle: Any, x: float, y: float, theta: float) -> FloatArray:
    """Corners of the rectangular body with the rear axle at (x, y)."""
    back, front = -vehicle.rear_hang, vehicle.wheelbase + vehicle.front_hang
    half = vehicle.width / 2.0
    corners = np.array([[back, -half], [front, -half], [front, half], [back, half]])
    rotation = np.array([[np.cos(theta), -np.sin(theta)], [np.sin(theta), np.cos(theta)]])
    points: FloatArray = corners @ rotation.T + [x, y]
    return points


def _discs(vehicle: Any, x: float, y: float, theta: float) -> FloatArray:
    """Centres of the footprint discs (the covering circle's alone for one disc)."""
    offsets = vehicle.footprint()[0]
    centres: FloatArray = np.column_stack([x + offsets * np.cos(theta), y + offsets * np.sin(theta)])
    return centres


def plan_views(scenario: Scenario, result: PlanResult | Trajectory, snapshots: int = 6) -> Figure:
    """Figs. 4-5: the rough path (Stage 1) and the optimized trajectory (Stage 2) among the obstacle
    tubes in x-y-t, and in the plane with the body and its collision discs at a few instants. Given
    a trajectory alone (e.g. a closed-loop run's executed motion), that trajectory."""
    plt = _pyplot()
    fig = plt.figure(figsize=(13, 8.5), layout="constrained")
    space = fig.add_subplot(2, 1, 1, projection="3d")
    _obstacle_tubes(space, scenario)
    trajectory: Trajectory | None
    if isinstance(result, Trajectory):
        path, trajectory, title, label = None, result, "executed", "executed"
    else:
        path, trajectory, title, label = result.stage1.path, result.trajectory, result.status.value, "Stage 2 trajectory"
    # Both drawn for the same point of the vehicle: the one Stage 1 searched for.
    point = "P" if path is not None and path.point == "rear_axle" else "G"
    if trajectory is not None:
        tx, ty = (trajectory.x, trajectory.y) if point == "P" else trajectory.centre(scenario.vehicle.centre_offset)
    if path is not None:
        space.plot(path.x, path.y, path.t, "o-", color="tab:blue", ms=2.5, lw=1.2, label=f"Stage 1 rough path ({point})")
    if trajectory is not None:
        space.plot(tx, ty, trajectory.t, "-", color="tab:red", lw=2.0, label=f"{label} ({point})")
    _xyt_axes(space, scenario)
    space.legend(loc="upper left", fontsize=8)
    space.set_title(f"x-y-t: {title}")

    plane = fig.add_subplot(2, 1, 2)
    _frame_map(plane, scenario)
    if path is not None:
        plane.plot(path.x, path.y, "o--", color="tab:blue", ms=3, lw=1.0, label=f"Stage 1 rough path ({point})")
    if trajectory is not None:
        plane.plot(tx, ty, "-", color="tab:red", lw=1.8, label=f"{label} ({point})")
        vehicle = scenario.vehicle
        picks = np.linspace(0, len(trajectory.t) - 1, snapshots).round().astype(int)
        cmap = plt.get_cmap(TIME_MAP)
        positions = scenario.obstacle_positions(trajectory.t[picks])
        for n, k in enumerate(picks):
            colour = cmap(trajectory.t[k] / scenario.horizon)
            x, y, theta = trajectory.x[k], trajectory.y[k], trajectory.theta[k]
            plane.add_patch(plt.Polygon(_footprint(vehicle, x, y, theta), closed=True, fill=False, color=colour, lw=1.2))
            centre = (x + vehicle.centre_offset * np.cos(theta), y + vehicle.centre_offset * np.sin(theta))
            for disc in _discs(vehicle, x, y, theta):
                plane.add_patch(plt.Circle(disc, vehicle.footprint()[1], fill=False, ls=":", color=colour, lw=1.0))
            for obstacle, where in zip(scenario.obstacles, positions[:, n]):
                if not _is_static(obstacle):
                    plane.add_patch(plt.Circle(where, obstacle.radius, color=colour, alpha=0.35))
            plane.annotate(f"{trajectory.t[k]:.0f} s", centre, ha="center", va="bottom", path_effects=_outlined(), **OUTLINED)
    static = [o for o in scenario.obstacles if _is_static(o)]
    for index, obstacle in enumerate(static):
        where = obstacle.trajectory.positions(np.zeros(1))[0]
        plane.add_patch(
            plt.Circle(where, obstacle.radius, color="0.55", alpha=0.6, hatch="//", label="static obstacle" if index == 0 else None)
        )
    if trajectory is not None:
        _time_bar(fig, plane, scenario)
        outside = _leaves_map(scenario, trajectory)
        if outside:
            plane.plot([], [], " ", label="the body may reach past the map's edge: only G is kept inside")
    _legend_below(plane, columns=3)
    cover = "covering circle" if scenario.vehicle.discs == 1 else f"{scenario.vehicle.discs} collision discs"
    plane.set_title(f"plane: body and {cover} with the obstacles at the same instants (colour = time)")
    return cast("Figure", fig)


def _leaves_map(scenario: Scenario, trajectory: Trajectory) -> bool:
    """Whether the drawn body reaches past the map's edge anywhere (the plan keeps G inside)."""
    vehicle, bounds = scenario.vehicle, scenario.map
    corners = np.concatenate([_footprint(vehicle, x, y, th) for x, y, th in zip(trajectory.x, trajectory.y, trajectory.theta)])
    return bool(
        (corners[:, 0] < bounds.x_min).any()
        or (corners[:, 0] > bounds.x_max).any()
        or (corners[:, 1] < bounds.y_min).any()
        or (corners[:, 1] > bounds.y_max).any()
    )


def profiles(scenario: Scenario, result: PlanResult) -> Figure:
    """v, phi, a and omega over time against the bounds (1b)-(1e); controls drawn as held steps."""
    plt = _pyplot()
    fig, axes = plt.subplots(4, 1, figsize=(9, 8), sharex=True, layout="constrained")
    trajectory, vehicle = result.trajectory, scenario.vehicle
    rows = [
        ("v", "v (m/s)", vehicle.v_max),
        ("phi", "phi (rad)", vehicle.phi_max),
        ("a", "a (m/s²)", vehicle.a_max),
        ("omega", "omega (rad/s)", vehicle.omega_max),
    ]
    for ax, (name, label, bound) in zip(axes, rows):
        if trajectory is not None:
            values = getattr(trajectory, name)
            if name in ("a", "omega"):
                ax.step(trajectory.t, values, where="post", color="tab:red")
            else:
                ax.plot(trajectory.t, values, color="tab:red")
        for sign in (-1, 1):
            ax.axhline(sign * bound, color="0.4", ls="--", lw=0.8)
        ax.set_ylabel(label)
        ax.set_ylim(-1.25 * bound, 1.25 * bound)
        ax.grid(alpha=0.3)
    axes[-1].set_xlabel("t (s)")
    axes[0].set_title(f"profiles and bounds: {result.status.value}")
    return cast("Figure", fig)


def animate(
    scenario: Scenario,
    result: PlanResult | Trajectory | None,
    path: str | os.PathLike[str],
    frames: int = 61,
    fps: int = 10,
    *,
    overwrite: bool = True,
) -> None:
    """Writes a GIF of the obstacles and, given a result or a trajectory, the AGV moving along it
    (atomically, :mod:`fsto.output`; ``overwrite=False`` keeps an existing file)."""
    trajectory = result if isinstance(result, Trajectory) or result is None else result.trajectory
    _animate(scenario, [(scenario.vehicle, trajectory)], path, frames, fps, overwrite)


def animate_fleet(
    fleet: Fleet, result: FleetResult, path: str | os.PathLike[str], frames: int = 61, fps: int = 10, *, overwrite: bool = True
) -> None:
    """Writes a GIF of every vehicle of a fleet plan moving among the external obstacles."""
    movers = [(member.vehicle, None if planned is None else planned.trajectory) for member, planned in zip(fleet.vehicles, result.results)]
    _animate(fleet.scenario(0), movers, path, frames, fps, overwrite)


def _animate(
    scenario: Scenario,
    movers: list[tuple[Vehicle, Trajectory | None]],
    path: str | os.PathLike[str],
    frames: int,
    fps: int,
    overwrite: bool,
) -> None:
    """The GIF of the scenario's obstacles and of each vehicle moving along its trajectory (a vehicle
    without one is not drawn), one colour per vehicle when there are several."""
    plt = _pyplot()
    try:
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from PIL import Image
    except ImportError:
        raise PlottingUnavailableError("GIFs need Pillow: pip install pillow") from None
    fig, ax = plt.subplots(figsize=_figure_size(scenario, 10, 1.0), layout="constrained", dpi=80)
    _frame_map(ax, scenario)
    times = _times(scenario, frames)
    positions = scenario.obstacle_positions(times)
    circles = [
        ax.add_patch(plt.Circle(positions[i, 0], o.radius, color="tab:orange", alpha=0.7, label="obstacle" if i == 0 else None))
        for i, o in enumerate(scenario.obstacles)
    ]
    colours = plt.get_cmap("tab10")
    drawn: list[tuple[Vehicle, Trajectory, Any, list[Any]]] = []
    for index, (vehicle, trajectory) in enumerate(movers):
        if trajectory is None:
            continue
        colour = "tab:blue" if len(movers) == 1 else colours(index % 10)
        name = "AGV body" if len(movers) == 1 else f"vehicle {index}"
        body = ax.add_patch(plt.Polygon(np.zeros((4, 2)), closed=True, color=colour, alpha=0.8, label=name))
        offsets, radius = vehicle.footprint()
        discs = [ax.add_patch(plt.Circle((0, 0), radius, fill=False, ls=":", color=colour)) for _ in offsets]
        ax.plot(trajectory.x, trajectory.y, "-", color="tab:red" if len(movers) == 1 else colour, lw=1.0, alpha=0.6,
                label="path of P" if len(movers) == 1 else None)  # fmt: skip
        drawn.append((vehicle, trajectory, body, discs))
    _legend_below(ax)
    label = ax.set_title("t = 0.0 s")
    moving = [*circles, *(patch for _, _, body, discs in drawn for patch in (body, *discs)), label]
    # The map, the paths and the legend are drawn once, with the layout fixed after that draw; each
    # frame redraws only the moving artists over that background.
    canvas: Any = FigureCanvasAgg(fig)
    canvas.draw()
    fig.set_layout_engine("none")
    for artist in moving:
        artist.set_animated(True)
    canvas.draw()
    background = canvas.copy_from_bbox(fig.bbox)
    images = []
    for frame, t in enumerate(times):
        for circle, where in zip(circles, positions[:, frame]):
            circle.center = where
        for vehicle, trajectory, body, discs in drawn:
            x, y, theta = (float(np.interp(t, trajectory.t, getattr(trajectory, n))) for n in ("x", "y", "theta"))
            body.set_xy(_footprint(vehicle, x, y, theta))
            for disc, centre in zip(discs, _discs(vehicle, x, y, theta)):
                disc.center = centre
        label.set_text(f"t = {t:.1f} s")
        canvas.restore_region(background)
        for artist in moving:
            fig.draw_artist(artist)
        images.append(Image.fromarray(np.asarray(canvas.buffer_rgba())[..., :3]))
    plt.close(fig)

    def write(temporary: Path) -> None:
        images[0].save(temporary, format="GIF", save_all=True, append_images=images[1:], duration=round(1000 / fps), loop=0)

    output.write_with(path, write, overwrite=overwrite)


def fleet_view(fleet: Fleet, result: FleetResult, snapshots: int = 5) -> Figure:
    """Every vehicle of a fleet plan in one plane view: each vehicle's path of G in its own colour,
    its body at a few common instants, the static geometry and the external obstacles' paths."""
    plt = _pyplot()
    scenario = fleet.scenario(0)
    fig = plt.figure(figsize=_figure_size(scenario, 11.0, 2.4), layout="constrained")
    ax = fig.add_subplot(1, 1, 1)
    _frame_map(ax, scenario, ends=False)
    times = _times(scenario, 201)
    for points in scenario.obstacle_positions(times):
        ax.plot(points[:, 0], points[:, 1], "-", color="tab:orange", lw=0.8, alpha=0.5)
    colours = plt.get_cmap("tab10")
    instants = np.linspace(0.0, fleet.horizon, snapshots)
    for index, (member, planned) in enumerate(zip(fleet.vehicles, result.results)):
        colour = colours(index % 10)
        ax.plot(member.start.x, member.start.y, "o", color=colour, ms=4)
        ax.plot(member.goal.x, member.goal.y, "*", color=colour, ms=9)
        if planned is None or planned.trajectory is None:
            continue
        trajectory = planned.trajectory
        gx, gy = trajectory.centre(member.vehicle.centre_offset)
        ax.plot(gx, gy, "-", color=colour, lw=1.6, label=f"vehicle {index}: {planned.status.value}")
        for x, y, theta, *_ in trajectory.sample(instants):
            ax.add_patch(plt.Polygon(_footprint(member.vehicle, x, y, theta), fill=False, ec=colour, lw=0.8))
    clearance = result.pair_clearance()
    shown_clearance = "" if clearance is None else f", certified clearance {clearance:.2f} m"
    order = list(result.order)
    ax.set_title(f"fleet of {len(fleet.vehicles)}: {result.status.value}, order {order}{shown_clearance} (bodies every {instants[1]:g} s)")
    _legend_below(ax, columns=4)
    return cast("Figure", fig)


def save_figure(figure: Any, path: str | os.PathLike[str], *, overwrite: bool = True) -> None:
    """Writes a figure (the format by the name's suffix) atomically, then closes it."""
    plt = _pyplot()
    try:
        output.write_with(path, lambda temporary: figure.savefig(temporary, dpi=110), overwrite=overwrite)
    finally:
        plt.close(figure)


def figure_names(motion: bool, controls: bool) -> list[str]:
    """The files :func:`save_figures` writes: the obstacles and the occupancy; the plan view given a
    motion; the control profiles given a plan's result."""
    return ["obstacles.png", "occupancy.png", *(["plan.png"] if motion else []), *(["profiles.png"] if controls else [])]


def save_figures(
    scenario: Scenario, result: PlanResult | Trajectory | None, directory: str | os.PathLike[str], *, overwrite: bool = True
) -> list[str]:
    """Writes every figure that applies to ``result`` (a plan, an executed motion, or none;
    :func:`figure_names`) as PNG into ``directory``; returns the paths."""
    _pyplot()
    output.makedirs(directory)
    draw: dict[str, Callable[[], Any]] = {
        "obstacles.png": lambda: obstacle_paths(scenario),
        "occupancy.png": lambda: occupancy_views(scenario),
    }
    if result is not None:
        draw["plan.png"] = lambda: plan_views(scenario, result)
    if isinstance(result, PlanResult):
        draw["profiles.png"] = lambda: profiles(scenario, result)
    written = []
    for name in figure_names(result is not None, isinstance(result, PlanResult)):
        target = os.path.join(directory, name)
        save_figure(draw[name](), target, overwrite=overwrite)
        written.append(target)
    return written
