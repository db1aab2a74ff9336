"""Random closed rectilinear rooms that the hand-written follower solves.

``generate_room(seed)`` returns map text in ``room_from_map``'s format; the
same room is ``load_room("generated:<seed>")`` (``roomnames.py``).  A
candidate is drawn from the sub-seed ``SeedSequence([seed, attempt])``:

- a rectangle of ``rows`` x ``cols`` cells, outer walls included, at most
  ``BOX`` x ``BOX`` (so every room pads to one layout, ``LAYOUT``);
- ``notches``: recesses of the outer wall, 2-4 cells wide and 1-2 deep;
- ``protrusions``: wall blocks 1-3 wide and 1-3 deep standing in from the
  outer wall; a feature that would leave a corridor one cell wide (a free
  cell outside every free 2 x 2 block) or disconnect the free cells is
  skipped;
- ``pillars``: isolated wall blocks (1 x 1, 1 x 2, 2 x 1) one or two free
  cells from the outer wall, never in the open middle, where a wall
  follower could not reach them;
- one start on a wall-adjacent cell with the outer wall on the robot's
  right, heading along it.

A candidate is kept when the follower (``follower.py``, default gains and
simulator, 1000 steps) visits every wall-adjacent cell; else the next
attempt is drawn (``generate_room_info`` counts the redraws).  The check
runs in fixed batches of ``CHECK_BATCH`` rooms, so a seed's room does not
depend on the other seeds generated with it.  Pillars are off by default:
the follower keeps to the outer wall and rarely visits a pillar's far side,
so most candidates with one are redrawn (``python -m
sims.wallfollow.generate`` prints ``redraw_stats``).
"""

from __future__ import annotations

import functools
from typing import Iterable, NamedTuple, Sequence

import jax
import jax.numpy as jnp
import numpy as np

from .follower import DEFAULT_GAINS, wall_follower
from .robot import sim_params
from .rooms import Room, room_from_map, stack_rooms
from .simulate import rollout

BOX = 21
LAYOUT = dict(max_segments=64, grid_shape=(BOX, BOX))
CHECK_BATCH = 16
CHECK_STEPS = 1000
MAX_ATTEMPTS = 1000
DEFAULT_OPTIONS = dict(rows=(10, BOX), cols=(10, BOX), protrusions=(0, 4), notches=(0, 3), pillars=0)
MIN_SIZE = 7

_SIDES = "NESW"
# Heading marker -> (right, ahead) offsets (row, col) in the text's order.
_START_DIRS = {">": ((1, 0), (0, 1)), "^": ((0, 1), (-1, 0)), "<": ((-1, 0), (0, -1)), "v": ((0, -1), (1, 0))}


class GeneratedRoom(NamedTuple):
    """One generated room: its seed, map text and the number of candidates
    drawn and rejected before it (invalid, or not covered by the follower).
    ``room()`` parses it, named ``generated:<seed>`` (whatever the options)."""

    seed: int
    text: str
    redraws: int

    def room(self) -> Room:
        return room_from_map(self.text, name=f"generated:{self.seed}")


# ---------------------------------------------------------------------------
# Options


def _span(name, value, lo, hi):
    if isinstance(value, (int, np.integer)) and not isinstance(value, bool):
        a = b = int(value)
    else:
        try:
            a, b = (int(v) for v in value)
        except (TypeError, ValueError):
            raise ValueError(f"{name} must be an int or a (low, high) pair of ints, got {value!r}") from None
    if not lo <= a <= b <= hi:
        raise ValueError(f"{name} must lie within [{lo}, {hi}] with low <= high, got {value!r}")
    return a, b


def _options(**kw):
    unknown = sorted(set(kw) - set(DEFAULT_OPTIONS))
    if unknown:
        raise TypeError(f"unknown room generator option(s) {unknown}; known: {list(DEFAULT_OPTIONS)}")
    o = {**DEFAULT_OPTIONS, **kw}
    return (
        _span("rows", o["rows"], MIN_SIZE, BOX),
        _span("cols", o["cols"], MIN_SIZE, BOX),
        _span("protrusions", o["protrusions"], 0, 64),
        _span("notches", o["notches"], 0, 64),
        _span("pillars", o["pillars"], 0, 64),
    )


def _check_seed(seed):
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ValueError(f"seed must be a non-negative integer, got {seed!r}")
    return int(seed)


# ---------------------------------------------------------------------------
# Drawing one candidate


def _connected(free: np.ndarray) -> bool:
    cells = np.argwhere(free)
    if not len(cells):
        return False
    reached = np.zeros_like(free)
    stack = [tuple(cells[0])]
    reached[stack[0]] = True
    while stack:
        r, c = stack.pop()
        for rr, cc in ((r - 1, c), (r + 1, c), (r, c - 1), (r, c + 1)):
            if free[rr, cc] and not reached[rr, cc]:
                reached[rr, cc] = True
                stack.append((rr, cc))
    return bool(reached.sum() == free.sum())


def _thick(free: np.ndarray) -> bool:
    """Every free cell lies in some all-free 2 x 2 block."""
    block = free[:-1, :-1] & free[:-1, 1:] & free[1:, :-1] & free[1:, 1:]
    covered = np.zeros_like(free)
    covered[:-1, :-1] |= block
    covered[:-1, 1:] |= block
    covered[1:, :-1] |= block
    covered[1:, 1:] |= block
    return bool(np.all(covered[free]))


def _exterior(free: np.ndarray) -> np.ndarray:
    """Wall cells 8-connected to the map's border."""
    wall = ~free
    out = np.zeros_like(free)
    n_rows, n_cols = free.shape
    stack = [(r, c) for r in range(n_rows) for c in range(n_cols) if (r in (0, n_rows - 1) or c in (0, n_cols - 1))]
    for rc in stack:
        out[rc] = True
    while stack:
        r, c = stack.pop()
        for dr in (-1, 0, 1):
            for dc in (-1, 0, 1):
                rr, cc = r + dr, c + dc
                if 0 <= rr < n_rows and 0 <= cc < n_cols and wall[rr, cc] and not out[rr, cc]:
                    out[rr, cc] = True
                    stack.append((rr, cc))
    return out


def _chebyshev_to(mask: np.ndarray) -> np.ndarray:
    """Per cell, the Chebyshev distance to the nearest True cell of ``mask``."""
    pts = np.argwhere(mask)
    rr, cc = np.indices(mask.shape)
    d = np.maximum(np.abs(rr[..., None] - pts[:, 0]), np.abs(cc[..., None] - pts[:, 1]))
    return d.min(axis=-1)


class _Features(NamedTuple):
    """One candidate's random draws: the map's size, and per feature its
    side or shape, its sizes and a uniform ``u`` in [0, 1) that places it."""

    n_rows: int
    n_cols: int
    notches: list  # (side, depth, width, u)
    protrusions: list  # (side, width, depth, u)
    pillars: list  # (shape, gap, u)
    start_u: float


class _Box(NamedTuple):
    """The base rectangle's free rows ``top..bottom`` and columns
    ``left..right`` (inclusive), in the text's order."""

    top: int
    bottom: int
    left: int
    right: int

    def extent(self, side: str) -> tuple[int, int]:
        """The rectangle's span along ``side``'s wall."""
        return (self.left, self.right) if side in "NS" else (self.top, self.bottom)


def _draw_features(seed: int, attempt: int, opts) -> _Features:
    """Every random draw of a candidate, in a fixed order, before any is
    used: a feature that is skipped never shifts the draws of the next."""
    rows, cols, n_prot, n_notch, n_pill = opts
    rng = np.random.default_rng(np.random.SeedSequence([seed, attempt]))
    n_rows = int(rng.integers(rows[0], rows[1] + 1))
    n_cols = int(rng.integers(cols[0], cols[1] + 1))
    notches = [
        (_SIDES[rng.integers(4)], int(rng.integers(1, 3)), int(rng.integers(2, 5)), float(rng.random()))
        for _ in range(int(rng.integers(n_notch[0], n_notch[1] + 1)))
    ]
    protrusions = [
        (_SIDES[rng.integers(4)], int(rng.integers(1, 4)), int(rng.integers(1, 4)), float(rng.random()))
        for _ in range(int(rng.integers(n_prot[0], n_prot[1] + 1)))
    ]
    pillars = [
        (int(rng.integers(3)), int(rng.integers(1, 3)), float(rng.random()))
        for _ in range(int(rng.integers(n_pill[0], n_pill[1] + 1)))
    ]
    return _Features(n_rows, n_cols, notches, protrusions, pillars, float(rng.random()))


def _base_rectangle(n_rows: int, n_cols: int, notches: list) -> tuple[_Box, list]:
    """The base rectangle, leaving room in the outer wall for the notches,
    and the notches to place (none when that room would leave the rectangle
    under 4 x 4)."""
    margin = {s: 0 for s in _SIDES}
    for side, depth, _, _ in notches:
        margin[side] = max(margin[side], depth)
    box = _Box(1 + margin["N"], n_rows - 2 - margin["S"], 1 + margin["W"], n_cols - 2 - margin["E"])
    if box.bottom - box.top + 1 < 4 or box.right - box.left + 1 < 4:
        return _Box(1, n_rows - 2, 1, n_cols - 2), []
    return box, notches


def _add_notches(free: np.ndarray, box: _Box, notches: list) -> np.ndarray:
    """Recesses of the outer wall, each kept only if no corridor one cell
    wide results."""
    top, bottom, left, right = box
    for side, depth, width, u in notches:
        lo, hi = box.extent(side)
        span = hi - lo + 1 - 2  # keep a base cell between the notch and the corner
        width = min(width, span)
        if width < 2:
            continue
        p = lo + 1 + int(u * (span - width + 1))
        trial = free.copy()
        if side == "N":
            trial[top - depth : top, p : p + width] = True
        elif side == "S":
            trial[bottom + 1 : bottom + 1 + depth, p : p + width] = True
        elif side == "W":
            trial[p : p + width, left - depth : left] = True
        else:
            trial[p : p + width, right + 1 : right + 1 + depth] = True
        if _thick(trial):
            free = trial
    return free


def _add_protrusions(free: np.ndarray, box: _Box, protrusions: list) -> np.ndarray:
    """Wall blocks standing in from the outer wall, each kept only if the
    free cells stay many, connected and without a one-cell corridor."""
    top, bottom, left, right = box
    for side, width, depth, u in protrusions:
        lo, hi = box.extent(side)
        width = min(width, hi - lo)
        p = lo + int(u * (hi - lo + 1 - width + 1))
        trial = free.copy()
        if side == "N":
            trial[top : top + depth, p : p + width] = False
        elif side == "S":
            trial[bottom - depth + 1 : bottom + 1, p : p + width] = False
        elif side == "W":
            trial[p : p + width, left : left + depth] = False
        else:
            trial[p : p + width, right - depth + 1 : right + 1] = False
        if trial.sum() >= 12 and _connected(trial) and _thick(trial):
            free = trial
    return free


def _add_pillars(free: np.ndarray, pillars: list) -> np.ndarray:
    """Isolated wall blocks ``gap`` free cells from the outer wall (see the
    module docstring), each kept only if the free cells stay connected."""
    n_rows, n_cols = free.shape
    for shape, gap, u in pillars:
        h, w = ((1, 1), (1, 2), (2, 1))[shape]
        dist = _chebyshev_to(_exterior(free))
        near_wall = _chebyshev_to(~free)
        cands = []
        for r in range(1, n_rows - h):
            for c in range(1, n_cols - w):
                # The block and its 8 neighbours free (an isolated pillar), and
                # exactly `gap` free cells between it and the outer wall.
                if near_wall[r : r + h, c : c + w].min() >= 2 and dist[r : r + h, c : c + w].min() == gap + 1:
                    cands.append((r, c))
        if not cands:
            continue
        r, c = cands[int(u * len(cands))]
        trial = free.copy()
        trial[r : r + h, c : c + w] = False
        if _connected(trial):
            free = trial
    return free


def _starts(free: np.ndarray) -> list[tuple[int, int, str]]:
    """``(row, col, marker)`` of every start: the outer wall on the robot's
    right and ahead-right, the cell ahead free."""
    exterior = _exterior(free)
    starts = []
    for r, c in np.argwhere(free):
        for mark, ((rr, rc), (ar, ac)) in _START_DIRS.items():
            if exterior[r + rr, c + rc] and free[r + ar, c + ac] and exterior[r + ar + rr, c + ac + rc]:
                starts.append((int(r), int(c), mark))
    return starts


def _draw(seed: int, attempt: int, opts) -> str | None:
    """One candidate's map text (None when the draw leaves no valid start)."""
    feats = _draw_features(seed, attempt, opts)
    box, notches = _base_rectangle(feats.n_rows, feats.n_cols, feats.notches)
    free = np.zeros((feats.n_rows, feats.n_cols), bool)
    free[box.top : box.bottom + 1, box.left : box.right + 1] = True
    free = _add_notches(free, box, notches)
    free = _add_protrusions(free, box, feats.protrusions)
    free = _add_pillars(free, feats.pillars)
    starts = _starts(free)
    if not starts:
        return None
    r, c, mark = starts[int(feats.start_u * len(starts))]
    grid = np.where(free, ".", "#")
    grid[r, c] = mark
    return "\n".join("".join(row) for row in grid) + "\n"


def _candidate(seed: int, attempt: int, opts) -> tuple[str, Room] | None:
    """A valid candidate (text, room) that fits ``LAYOUT``, or None."""
    text = _draw(seed, attempt, opts)
    if text is None:
        return None
    room = room_from_map(text, name=f"generated:{seed}")
    try:
        room.arrays(**LAYOUT)
    except ValueError:
        return None
    return text, room


def draw_candidate(seed: int, attempt: int = 0, **options) -> str | None:
    """The map text of candidate ``attempt`` of ``seed``, before the follower
    check (None when that draw is invalid)."""
    got = _candidate(_check_seed(seed), int(attempt), _options(**options))
    return None if got is None else got[0]


# ---------------------------------------------------------------------------
# The follower check


def _follower(gains, readings):
    return wall_follower(gains, readings)


@functools.lru_cache(maxsize=None)
def _coverage_fn(n_steps: int):
    run = functools.partial(rollout, _follower, n_steps=n_steps)
    return jax.jit(jax.vmap(lambda g, room, p: run(g, room, p).covered, in_axes=(None, 0, None)))


def follower_coverage(rooms: Sequence[Room], n_steps: int = CHECK_STEPS, batch: int | None = CHECK_BATCH) -> np.ndarray:
    """``(len(rooms),)`` int: the wall-adjacent cells the follower (default
    gains, 2 m/s, default simulator) visits in ``n_steps`` steps, rooms
    padded to ``LAYOUT``.  ``batch``: rooms per vmapped rollout (the last
    batch padded with copies), or None for one rollout over all of them."""
    rooms = list(rooms)
    if not rooms:
        return np.zeros(0, int)
    fn = _coverage_fn(int(n_steps))
    gains = jnp.asarray(DEFAULT_GAINS, jnp.float32)
    params = sim_params()
    size = len(rooms) if batch is None else int(batch)
    out = []
    for i in range(0, len(rooms), size):
        chunk = rooms[i : i + size]
        padded = chunk + [chunk[0]] * (size - len(chunk))
        covered = np.asarray(fn(gains, stack_rooms(padded, **LAYOUT), params))
        out.append(covered[: len(chunk)])
    return np.concatenate(out).astype(int)


def _covers(rooms: Sequence[Room]) -> np.ndarray:
    got = follower_coverage(rooms)
    return got == np.array([r.wall_adjacent_count for r in rooms])


# ---------------------------------------------------------------------------
# Public entry points

_CACHE: dict = {}


def generate_rooms(seeds: Iterable[int], **options) -> list[GeneratedRoom]:
    """``generate_room_info`` for many seeds, the follower checks batched
    (same rooms as one seed at a time)."""
    seeds = [_check_seed(s) for s in seeds]
    opts = _options(**options)
    todo = [s for s in dict.fromkeys(seeds) if (s, opts) not in _CACHE]
    attempt = {s: 0 for s in todo}
    while todo:
        cands = []
        for s in todo:
            while True:
                got = _candidate(s, attempt[s], opts)
                if got is not None:
                    break
                attempt[s] += 1
                _check_attempts(s, attempt[s])
            cands.append((s, got))
        ok = _covers([room for _, (_, room) in cands])
        todo = []
        for (s, (text, _)), good in zip(cands, ok):
            if good:
                _CACHE[(s, opts)] = GeneratedRoom(s, text, attempt[s])
            else:
                attempt[s] += 1
                _check_attempts(s, attempt[s])
                todo.append(s)
    return [_CACHE[(s, opts)] for s in seeds]


def _check_attempts(seed, n):
    if n >= MAX_ATTEMPTS:
        raise RuntimeError(f"no room the follower covers in {MAX_ATTEMPTS} attempts for seed {seed}; relax the options")


def generate_room_info(seed: int, **options) -> GeneratedRoom:
    """``GeneratedRoom(seed, text, redraws)``; options as ``generate_room``."""
    return generate_rooms([seed], **options)[0]


def generate_room(
    seed: int,
    *,
    rows=DEFAULT_OPTIONS["rows"],
    cols=DEFAULT_OPTIONS["cols"],
    protrusions=DEFAULT_OPTIONS["protrusions"],
    notches=DEFAULT_OPTIONS["notches"],
    pillars=DEFAULT_OPTIONS["pillars"],
) -> str:
    """A random closed rectilinear room as map text (``room_from_map``'s
    format), deterministic in ``seed`` and the options.

    ``rows``, ``cols``: the map's size in cells, outer walls included (an
    int, or an inclusive ``(low, high)`` range, within 7..21);
    ``protrusions``, ``notches``, ``pillars``: how many to try to place (an
    int or a range; defaults ``DEFAULT_OPTIONS``: 10-21 rows and columns,
    0-4 protrusions, 0-3 notches, no pillars).  See the module docstring
    for the features, the start and the follower check."""
    return generate_room_info(
        seed, rows=rows, cols=cols, protrusions=protrusions, notches=notches, pillars=pillars
    ).text


def generated_room(seed: int) -> Room:
    """``load_room("generated:<seed>")``: the default-option room of ``seed``."""
    return generate_room_info(seed).room()


def generated_rooms(seeds: Iterable[int]) -> list[Room]:
    """``load_rooms("generated:...")``: the default-option rooms of ``seeds``."""
    return [g.room() for g in generate_rooms(seeds)]


def redraw_stats(n_seeds: int = 200, **options) -> dict:
    """Redraws over seeds ``0..n_seeds-1``: ``{"seeds", "redraws",
    "per_room", "rooms_redrawn"}`` (``python -m sims.wallfollow.generate``
    prints it)."""
    infos = generate_rooms(range(n_seeds), **options)
    redraws = [g.redraws for g in infos]
    return dict(
        seeds=n_seeds,
        redraws=int(sum(redraws)),
        per_room=float(np.mean(redraws)) if redraws else 0.0,
        rooms_redrawn=int(sum(r > 0 for r in redraws)),
    )


def main():
    import time

    t0 = time.time()
    stats = redraw_stats(200)
    print(
        f"{stats['seeds']} seeds: {stats['redraws']} redraws ({stats['per_room']:.3f} per room), "
        f"{stats['rooms_redrawn']} rooms redrawn at least once ({time.time() - t0:.1f} s)"
    )


if __name__ == "__main__":
    main()
