"""The rooms axis of ``gepjax bench --scaling``: cost against a room's walls.

Robot-steps per second of the rollout program (GEP-NN ramp, a fixed batch)
in rooms of growing complexity: env1 and env2, generated rooms from 12 x 12
to 21 x 21 cells (``generated:<seed>``, the default generator's options), and
denser 21 x 21 rooms drawn with more protrusions and notches than the
default generator places (``dense:<seed>``, not checked by the follower).
Each room is timed twice, interleaved: with every ray tested against every
wall (brute force) and with the per-cell wall lists of
``sims.wallfollow.cull``; the two must give the same fitness, bit for bit.
The record says which path the task picks on its own (``auto_cells``).

``python -m gepjax.experiments.bench_rooms --json docs/scaling-cpu.json
--plot docs/scaling-cpu.png`` runs this axis alone and merges it into an
existing scaling JSON (key ``room_complexity``), redrawing the figure.
"""

from __future__ import annotations

import argparse
import json
import os
import tempfile
import time

import jax
import numpy as np

# Square generated rooms of sides 12-21 among seeds 0-199 (the largest, 21 x
# 21, with its fewest and most segments), then denser rooms of 30-52 segments.
ROOMS = (
    "env1",
    "env2",
    "generated:116",
    "generated:68",
    "generated:16",
    "generated:170",
    "generated:93",
    "generated:197",
    "dense:23",
    "dense:11",
    "dense:13",
    "dense:17",
)
SMOKE_ROOMS = ("env2", "dense:17")
DENSE = dict(rows=21, cols=21, protrusions=(6, 16), notches=(3, 8))
PATHS = {"brute": None, "culled": "always"}


def room_selector(name: str, folder: str) -> str:
    """A config's room selector for ``name``: ``dense:<seed>`` is written as
    a map file into ``folder``; other names pass through."""
    if not name.startswith("dense:"):
        return name
    from sims.wallfollow.generate import draw_candidate

    seed = int(name.split(":", 1)[1])
    path = os.path.join(folder, f"dense{seed}.txt")
    with open(path, "w") as f:
        f.write(draw_candidate(seed, 0, **DENSE))
    return path


def _program(selector: str, path: str, robots: int, steps: int):
    from gepjax.experiments import bench
    from gepjax.experiments import sweep as sweeps
    from gepjax.problems.wallfollow import task

    old = task.CELL_WALLS
    task.CELL_WALLS = PATHS[path]
    try:
        cfg = sweeps.resolve(
            bench._config_path("gepnn-ramp"), [f"rooms=['{selector}']", f"seconds={steps * 0.05}", "dt=0.05"]
        )
        compiled, args, compile_s = bench.rollout_program(cfg, robots)
        room = task.instances(cfg)[0].params.room
    finally:
        task.CELL_WALLS = old
    return compiled, args, compile_s, room


def room_point(name: str, folder: str, robots: int, steps: int, repeat: int) -> dict:
    """One room's record: grid, segments, wall slots, cell-list length and,
    per path, compile time, robot-steps per second and ns per robot-step
    (best of ``repeat`` interleaved calls)."""
    from sims.wallfollow import load_room
    from sims.wallfollow.cull import auto_cells

    selector = room_selector(name, folder)
    room = load_room(selector)
    progs = {p: _program(selector, p, robots, steps) for p in PATHS}
    fits = {p: np.asarray(c(*a)) for p, (c, a, _, _) in progs.items()}
    if not np.array_equal(fits["brute"], fits["culled"]):
        raise RuntimeError(f"{name}: the per-cell wall lists changed the fitness")
    best = dict.fromkeys(PATHS, float("inf"))
    for _ in range(repeat):
        for p, (c, a, _, _) in progs.items():
            t = time.perf_counter()
            jax.block_until_ready(c(*a))
            best[p] = min(best[p], time.perf_counter() - t)
    plain = progs["brute"][3]
    out = {
        "room": name,
        "grid": list(room.shape),
        "segments": int(len(room.segments)),
        "wall_slots": int(plain.walls.shape[-2]),
        "cell_slots": int(progs["culled"][3].cells.shape[-2]),
        "auto": "brute" if auto_cells(plain, 1.8).cells is None else "culled",
        "robots": robots,
        "steps": steps,
    }
    for p in PATHS:
        rate = robots * steps / best[p]
        out[p] = {
            "compile_s": round(progs[p][2], 2),
            "run_s": round(best[p], 4),
            "robot_steps_per_s": round(rate),
            "ns_per_robot_step": round(1e9 / rate, 1),
        }
    return out


def rooms_scaling(rooms=ROOMS, robots: int = 2_000, steps: int = 200, repeat: int = 5) -> dict:
    """The rooms axis: ``{"machine", "robots", "steps", "rooms": [...]}``,
    one :func:`room_point` per room, printed as it goes."""
    from gepjax.experiments.bench import machine

    out = {"machine": machine(), "robots": robots, "steps": steps, "rooms": []}
    with tempfile.TemporaryDirectory() as folder:
        for name in rooms:
            r = room_point(name, folder, robots, steps, repeat)
            out["rooms"].append(r)
            print(
                f"room {name:14s} {r['grid'][0]:2d}x{r['grid'][1]:<2d} {r['segments']:3d} segments "
                f"({r['wall_slots']:2d} slots, lists {r['cell_slots']}): brute force "
                f"{r['brute']['ns_per_robot_step']:6.1f} ns, lists {r['culled']['ns_per_robot_step']:6.1f} ns "
                f"per robot-step (task: {r['auto']})",
                flush=True,
            )
    return out


def plot_rooms(ax, data: dict) -> None:
    """ns per robot-step against the segments, both paths, on ``ax``."""
    rooms = sorted(data["rooms"], key=lambda r: (r["segments"], r["grid"]))
    seg = [r["segments"] for r in rooms]
    for path, style, label in (("brute", "o-", "every wall"), ("culled", "s--", "per-cell wall lists")):
        ax.plot(seg, [r[path]["ns_per_robot_step"] for r in rooms], style, label=label)
    auto = [r[r["auto"]]["ns_per_robot_step"] for r in rooms]
    ax.plot(seg, auto, "x", color="k", label="the task's choice")
    for r in rooms:
        if not r["room"].startswith("generated:"):
            ax.annotate(
                r["room"],
                (r["segments"], r["brute"]["ns_per_robot_step"]),
                fontsize=7,
                textcoords="offset points",
                xytext=(3, 3),
            )
    ax.set_xlabel("wall segments (rooms 12 x 12 to 21 x 21 cells)")
    ax.set_ylabel("ns per robot-step")
    ax.set_title(f"cost against the room ({data['robots']} robots)")


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="python -m gepjax.experiments.bench_rooms", description=__doc__.split("\n")[0])
    p.add_argument("--json", required=True, metavar="PATH", help="scaling JSON to update (created when missing)")
    p.add_argument("--plot", default=None, metavar="PNG", help="redraw the scaling figure from the updated JSON")
    p.add_argument("--smoke", action="store_true", help="two rooms, 500 robots, 50 steps")
    args = p.parse_args(argv)
    data = {}
    if os.path.exists(args.json):
        with open(args.json) as f:
            data = json.load(f)
    if args.plot and not all(k in data for k in ("machine", "batch", "head")):
        from gepjax.errors import UserError

        raise UserError("--plot", f"{args.json} holds no other scaling axes to draw; run gepjax bench --scaling first")
    if args.smoke:
        data["room_complexity"] = rooms_scaling(SMOKE_ROOMS, robots=500, steps=50, repeat=2)
    else:
        data["room_complexity"] = rooms_scaling()
    with open(args.json, "w") as f:
        json.dump(data, f, indent=2)
    print(f"wrote {args.json}")
    if args.plot:
        from gepjax.experiments.bench import plot_scaling

        plot_scaling(data, args.plot)
        print(f"wrote {args.plot}")
    return 0


if __name__ == "__main__":
    from gepjax.errors import UserError

    try:
        raise SystemExit(main())
    except UserError as e:
        raise SystemExit(f"error: {e}") from None
