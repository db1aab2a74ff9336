"""Pictures of evolved controllers: the best robot of each variant driving
in each room, drawn by ``sims.wallfollow.render``.

Reads a results folder (``config.toml`` and the ``best_<variant>.npz``
arrays written by :func:`gepjax.experiments.sweep.save`), replays the best run's best
chromosome in the simulator and writes ``trajectory_<variant>_<room>.png``.
"""

from __future__ import annotations

import functools
import pathlib

import jax
import numpy as np

from gepjax.experiments.names import safe_name
from gepjax.genome import Population
from gepjax.program import decode

from . import task as _task


def eval_params_of(cfg):
    """The traced neuron-output parameters of a scalar config."""
    from gepjax.experiments.build import eval_params_of as _ep

    return _ep(cfg)


def best_rollout(cfg, genes, weights, room_index: int, room_in_entry: int = 0):
    """Replay one chromosome (``genes (G, L)``, ``weights (G, A)``) of a
    scalar wallfollow config in entry ``room_index`` of its room axis (room
    ``room_in_entry`` of a joint entry), with the config's sensing and
    collision rule and without noise; returns the ``RolloutResult`` with its
    trajectory."""
    spec = cfg.spec()
    tp = _task.instances(cfg)[room_index].params
    room = tp.room if tp.room_valid is None else jax.tree.map(lambda a: a[room_in_entry], tp.room)
    ep = eval_params_of(cfg)
    prog = decode(spec, Population(np.asarray(genes), np.asarray(weights)), ep)
    return _replay(spec, _task.n_steps(cfg), cfg.collision)(prog, room, tp.sim, tp.sensor_mask)


@functools.lru_cache(maxsize=None)
def _replay(spec, n_steps: int, collision: str = "swept"):
    """One compiled replay per genome layout: rooms and simulator parameters
    are traced, so every variant and room of a sweep shares it."""
    from sims.wallfollow import rollout

    controller = _task.controller_for(spec)
    return jax.jit(
        lambda prog, room, sim, mask: rollout(
            controller, prog, room, sim, n_steps, trajectory=True, sensor_mask=mask, collision=collision
        )
    )


def trajectory_figures(result, directory) -> list[pathlib.Path]:
    """For every variant and room, the trajectory of the run with the best
    final fitness.  Returns the PNG paths (nothing for toy tasks)."""
    from gepjax.experiments.config import expand_variants, load_config
    from gepjax.experiments.report import status
    from sims.wallfollow.render import save_room_figure

    d = pathlib.Path(directory)
    cfg = load_config(d / "config.toml")
    variants = {v.label: v.config for v in expand_variants(cfg)}
    final = np.asarray(result.best_fitness)[..., -1]  # (V, R, runs)
    written = []
    for vi, label in enumerate(result.variants):
        f = d / f"best_{safe_name(label)}.npz"
        if label not in variants or not f.exists():
            continue
        arrs = np.load(f)
        entries = _task.room_entries(variants[label])
        status(
            f"drawing the trajectories and networks of {label} (variant {vi + 1} of {len(result.variants)}, "
            f"{len(result.rooms)} room(s)) ..."
        )
        for ri, room in enumerate(result.rooms):
            k = int(np.argmax(final[vi, ri]))
            for j, r in enumerate(entries[ri].rooms):
                res = best_rollout(variants[label], arrs["genes"][ri, k], arrs["weights"][ri, k], ri, j)
                where = room if len(entries[ri].rooms) == 1 else f"{r.name} (trained on {room})"
                title = (
                    f"{label} in {where}, run {k}: fitness {float(res.fitness):.0f}, "
                    f"covered {int(res.covered)}, collisions {int(res.collisions)}"
                )
                stem = room if len(entries[ri].rooms) == 1 else f"{room}_{r.name}"
                p = d / f"trajectory_{safe_name(label)}_{safe_name(stem)}.png"
                save_room_figure(r, p, trajectory=np.asarray(res.trajectory), title=title)
                written.append(p)
            written.append(network_figure(d, label, room, k))
    return written


def network_figure(directory, label: str, room: str, run: int) -> pathlib.Path:
    """The drawn network of one run's best controller (the paper's Figures
    1-3 for GEP-NN, an expression tree for IFLTE), ``network_<variant>_<room>.png``."""
    from gepjax.experiments.drawing import plot_network
    from gepjax.experiments.export import export_document
    from gepjax.experiments.safeio import atomic_path

    d = pathlib.Path(directory)
    fig = plot_network(export_document(d, label, room, run))
    p = d / f"network_{safe_name(label)}_{safe_name(room)}.png"
    with atomic_path(p) as tmp:
        fig.savefig(tmp, dpi=110)
    return p
