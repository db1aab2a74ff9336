"""Pictures of rooms and runs with matplotlib's object API.

Shows what equation (8) rewards (the wall-adjacent cells of Table I, shaded)
and what a controller did (its trajectory), with both axes in metres and a
legend for the start pose, the path, the end pose and the wall-adjacent
cells (one entry per path up to eight, a colour bar past that).
``animate_rollout`` writes an animated GIF of a run (matplotlib's animation
with the pillow writer), the robot labelled "robot" until the last frame's
"end".

Figures are ``matplotlib.figure.Figure`` objects saved through the Agg
canvas: importing this module never selects a backend or touches pyplot, so
a user's interactive backend stays as it was.
"""

from __future__ import annotations

import math

import numpy as np
from matplotlib import animation
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.colors import to_rgba
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.patches import Circle, FancyArrow, Patch, Rectangle

from .rooms import Room

RADIUS = 0.3
WALL_COLOR = "0.35"
ADJACENT_COLOR = "#cfe3f7"
START_COLOR = "tab:red"
MAX_ASPECT = 4.0
# Rooms with more wall and wall-adjacent cells than this draw them as one
# image: a patch per cell takes minutes to draw for a 1024 x 64 map.
MAX_CELL_PATCHES = 1000
PATH_COLORS = ("tab:orange", "tab:purple", "tab:green", "tab:brown", "tab:pink", "tab:olive", "tab:cyan", "tab:gray")


def new_figure(room: Room, width: float = 6.0) -> tuple[Figure, object]:
    """A Figure (with an Agg canvas) and one axes sized to ``room``'s aspect,
    room for the legend below."""
    n_rows, n_cols = room.shape
    # A tall, narrow room (a corridor) is drawn no taller than MAX_ASPECT widths,
    # so that its PNG and each GIF frame stay a few thousand pixels.
    fig = Figure(figsize=(width, width * min(n_rows / n_cols, MAX_ASPECT) + 0.9), layout="constrained")
    FigureCanvasAgg(fig)
    return fig, fig.add_subplot()


def _trajectories(trajectory) -> list[np.ndarray]:
    if trajectory is None:
        return []
    if isinstance(trajectory, (list, tuple)):
        return [np.asarray(t) for t in trajectory]
    t = np.asarray(trajectory)
    return [t] if t.ndim == 2 else list(t)


def path_colors(n: int) -> list:
    """One colour per path: the named colours up to eight paths, then
    evenly spaced colours of viridis (told apart by a colour bar)."""
    if n <= len(PATH_COLORS):
        return list(PATH_COLORS[:n])
    from matplotlib import colormaps

    return [colormaps["viridis"](i / (n - 1)) for i in range(n)]


def _legend(ax, n_paths: int, end: str = "end") -> None:
    """The legend below the room: the start, each path (one entry each up to
    eight paths; past that a colour bar numbers them), the ``end`` marker
    and the wall-adjacent cells."""
    handles = [Line2D([], [], color=START_COLOR, marker=">", ls="", ms=8, label="start")]
    colors = path_colors(n_paths)
    if n_paths == 1:
        handles.append(Line2D([], [], color=colors[0], lw=1.2, label="path"))
    elif n_paths <= len(PATH_COLORS):
        handles += [Line2D([], [], color=c, lw=1.2, label=f"path {i + 1}") for i, c in enumerate(colors)]
    elif n_paths:
        from matplotlib.cm import ScalarMappable
        from matplotlib.colors import BoundaryNorm, ListedColormap

        norm = BoundaryNorm([i + 0.5 for i in range(n_paths + 1)], n_paths)
        cax = ax.inset_axes((1.03, 0.0, 0.04, 1.0))  # exactly the room's height, beside it
        bar = ax.figure.colorbar(ScalarMappable(norm, ListedColormap(colors)), cax=cax)
        bar.set_label(f"path (one per start, {n_paths})", fontsize=8)
        bar.set_ticks(sorted({1, n_paths, *range(5, n_paths + 1, 5)}))
        handles.append(Line2D([], [], color=colors[n_paths // 2], lw=1.2, label=f"paths ({n_paths}, colour bar)"))
    if n_paths:
        ring = colors[0] if n_paths == 1 else "0.2"
        handles.append(Line2D([], [], color=ring, marker="o", mfc="none", ls="", ms=9, label=end))
    handles.append(Patch(color=ADJACENT_COLOR, label="wall-adjacent cell"))
    # below the x label whatever the room's aspect: anchored at the axes' bottom edge, pushed down by
    # borderaxespad (in font sizes) past the tick labels and the label
    ax.legend(
        handles=handles,
        loc="upper center",
        bbox_to_anchor=(0.5, 0.0),
        borderaxespad=4.0,
        ncol=min(len(handles), 6),
        fontsize=8,
        frameon=False,
        handletextpad=0.4,
        columnspacing=1.2,
    )


def draw_room(room: Room, ax=None, trajectory=None, visited=None, title=None, legend: bool = True):
    """Draw ``room`` on ``ax`` (a new Figure's axes if None) and return the axes.

    Walls dark grey, wall-adjacent cells light blue, the start pose as a red
    arrow; ``trajectory``: (n, 3) poses (or a list of them, one colour each)
    as a line ending in the robot's disc; ``visited`` an optional (R, C) bool
    grid outlined in green.  Axes in metres; ``legend`` below the room.
    """
    if ax is None:
        _, ax = new_figure(room)
    n_rows, n_cols = room.shape
    if int((~room.free).sum() + room.wall_adjacent.sum()) > MAX_CELL_PATCHES:
        _draw_cells_as_image(ax, room, visited)
    else:
        for r in range(n_rows):
            for c in range(n_cols):
                y = n_rows - 1 - r
                if not room.free[r, c]:
                    ax.add_patch(Rectangle((c, y), 1, 1, color=WALL_COLOR, lw=0))
                elif room.wall_adjacent[r, c]:
                    ax.add_patch(Rectangle((c, y), 1, 1, color=ADJACENT_COLOR, lw=0))
                if visited is not None and visited[r, c]:
                    ax.add_patch(Rectangle((c + 0.05, y + 0.05), 0.9, 0.9, fill=False, ec="tab:green", lw=1))
    for x1, y1, x2, y2 in room.segments:
        ax.plot([x1, x2], [y1, y2], color="k", lw=1.5)
    paths = _trajectories(trajectory)
    starts = [p[0] for p in paths] if paths else [np.asarray(room.start)]
    for sx, sy, st in starts:
        ax.add_patch(
            FancyArrow(
                sx,
                sy,
                0.6 * math.cos(st),
                0.6 * math.sin(st),
                width=0.08,
                color=START_COLOR,
                length_includes_head=True,
                zorder=4,
            )
        )
    for traj, color in zip(paths, path_colors(len(paths))):
        ax.plot(traj[:, 0], traj[:, 1], color=color, lw=1.2, zorder=3)
        ax.add_patch(Circle(traj[-1, :2], RADIUS, fill=False, ec=color, lw=1.5, zorder=3))
    ax.set_xlim(0, n_cols)
    ax.set_ylim(0, n_rows)
    ax.set_aspect("equal")
    step = _tick_step(room, ax.figure.get_size_inches())
    ax.set_xticks(range(0, n_cols + 1, step))
    ax.set_yticks(range(0, n_rows + 1, step))
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_title(title if title is not None else room.name, fontsize=9)
    if legend:
        _legend(ax, len(paths))
    return ax


def _draw_cells_as_image(ax, room: Room, visited) -> None:
    """The walls and wall-adjacent cells as one image, the visited cells as
    outlines: a large room's figure, and every GIF frame of it, then draws
    in a time that does not grow with its cells."""
    n_rows, n_cols = room.shape
    rgba = np.zeros((n_rows, n_cols, 4))
    rgba[~room.free] = to_rgba(WALL_COLOR)
    rgba[room.wall_adjacent] = to_rgba(ADJACENT_COLOR)
    ax.imshow(rgba, extent=(0, n_cols, 0, n_rows), origin="upper", interpolation="nearest", zorder=0)
    if visited is not None:
        for r, c in np.argwhere(visited):
            ax.add_patch(Rectangle((c + 0.05, n_rows - 1 - r + 0.05), 0.9, 0.9, fill=False, ec="tab:green", lw=1))


def _tick_step(room: Room, size_inches) -> int:
    """A tick every 5 m, or a rounder step where the figure shows more than
    10 m an inch (a large room), so that the labels stay half an inch apart."""
    n_rows, n_cols = room.shape
    width, height = size_inches
    per_inch = max(n_cols / width, n_rows / max(height - 0.9, 0.1))
    return next((s for s in (5, 10, 20, 25, 50, 100, 200, 250, 500) if s >= 0.5 * per_inch), 1000)


def save_room_figure(room: Room, path, trajectory=None, title=None, dpi=100, visited=None):
    """Write a PNG (or any format matplotlib's Agg canvas writes) of
    :func:`draw_room`; returns ``path``."""
    fig, ax = new_figure(room)
    draw_room(room, ax, trajectory=trajectory, title=title, visited=visited)
    fig.savefig(path, dpi=dpi)
    return path


def rollout_animation(room: Room, trajectory, stride: int = 10, title=None):
    """The figure of :func:`animate_rollout`, its ``update(i)`` (draws frame
    ``i``) and the number of frames.  The robot's disc is labelled "robot"
    while it drives and "end" in the last frame."""
    traj = np.asarray(trajectory)
    frames = list(range(0, len(traj), stride))
    if frames[-1] != len(traj) - 1:
        frames.append(len(traj) - 1)
    fig, ax = new_figure(room, width=5.0)
    draw_room(room, ax, title=title, legend=False)
    ax.patches[-1].remove()  # the map's start arrow: draw the run's own
    st = traj[0]
    ax.add_patch(
        FancyArrow(
            st[0],
            st[1],
            0.6 * math.cos(st[2]),
            0.6 * math.sin(st[2]),
            width=0.08,
            color=START_COLOR,
            length_includes_head=True,
            zorder=4,
        )
    )
    _legend(ax, 1, end="robot")
    marker = ax.get_legend().get_texts()[2]
    color = PATH_COLORS[0]
    (line,) = ax.plot([], [], color=color, lw=1.2)
    disc = Circle(traj[0, :2], RADIUS, fill=False, ec=color, lw=1.5)
    ax.add_patch(disc)
    (heading,) = ax.plot([], [], color=color, lw=1.5)

    def update(i):
        k = frames[i]
        line.set_data(traj[: k + 1, 0], traj[: k + 1, 1])
        x, y, t = traj[k]
        disc.center = (x, y)
        heading.set_data([x, x + RADIUS * math.cos(t)], [y, y + RADIUS * math.sin(t)])
        marker.set_text("end" if i == len(frames) - 1 else "robot")
        return line, disc, heading, marker

    return fig, update, len(frames)


def animate_rollout(
    room: Room, trajectory, path, stride: int = 10, fps: int = 20, dpi: int = 60, title=None, progress=None
):
    """Write an animated GIF of a run: one frame per ``stride`` steps
    (:func:`rollout_animation`).

    ``trajectory``: (n_steps+1, 3) poses (``RolloutResult.trajectory`` or
    the reference's).  At the default ``stride=10`` and ``fps=20`` a
    50-second run plays in 5 seconds.  ``progress(k, n)`` hears of each
    frame ``k`` of ``n`` being drawn (matplotlib's ``progress_callback``).
    """
    fig, update, n = rollout_animation(room, trajectory, stride, title)
    anim = animation.FuncAnimation(fig, update, frames=n, blit=False)
    anim.save(path, writer=animation.PillowWriter(fps=fps), dpi=dpi, progress_callback=progress)
    return path
