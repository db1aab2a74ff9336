"""The robot's parts of ``gepjax bench``: each part of the simulator step
timed alone (sensing, control, motion) and the plain reference baseline (the
NumPy simulator of ``sims.wallfollow.reference`` driving the plain-Python
Karva evaluator of :mod:`gepjax.testing`)."""

from __future__ import annotations

import time

import jax
import jax.numpy as jnp

from gepjax import karva
from gepjax.errors import UserError
from gepjax.genome import Population
from gepjax.testing.reference import reference_evaluate

from . import task as _task


def _time(fn, *args, repeat: int = 1):
    out = fn(*args)
    jax.block_until_ready(out)
    best = float("inf")
    for _ in range(repeat):
        t = time.perf_counter()
        out = fn(*args)
        jax.block_until_ready(out)
        best = min(best, time.perf_counter() - t)
    return best, out


def _sharded(fn, mesh):
    """``fn`` over a batch split across the mesh, like the sweep's programs."""
    P = jax.sharding.PartitionSpec
    axis = mesh.axis_names[0]
    return jax.jit(jax.shard_map(fn, mesh=mesh, in_specs=(P(axis), P(), P()), out_specs=P(axis), check_vma=False))


def _part_loops(spec, n_steps: int, mesh):
    """Batched ``n_steps``-long loops of the full rollout and of each part of
    its step alone.  Each part's loop carries a tiny dependency from one
    iteration to the next so that XLA can neither hoist it nor drop it."""
    from sims.wallfollow import rollout, simulate
    from sims.wallfollow.geometry import readings_from_distances

    apply = _task.controller_for(spec)

    def full(prog, room, sim):
        return rollout(apply, prog, room, sim, n_steps).fitness

    def start(room, prog):
        eps = 1e-3 * jax.tree.leaves(prog)[0].ravel()[0].astype(jnp.float32)  # differs per robot
        return room.start[0] + eps, room.start[1], room.start[2]

    def sensing(prog, room, sim):
        def body(c, _):
            x, y, t = c
            d = readings_from_distances(
                simulate.ray_distances(x, y, jnp.cos(t), jnp.sin(t), room.walls), sim.radius, sim.sensor_range
            )
            return (x + 1e-9 * d.sum(), y, t), None

        return jax.lax.scan(body, start(room, prog), None, length=n_steps)[0][0]

    def control(prog, room, sim):
        def body(r, _):
            out = apply(prog, r)
            return r + 1e-9 * (out[0] + out[1]), None

        return jax.lax.scan(body, jnp.full((8,), 0.75, jnp.float32), None, length=n_steps)[0][0]

    def motion(prog, room, sim):
        def body(c, _):
            x, y, t = c
            x, y, t, _ = simulate.step_robot(room, sim, x, y, t, 1.0 + 1e-3 * x, 1.2)
            return (x, y, t), None

        return jax.lax.scan(body, start(room, prog), None, length=n_steps)[0][0]

    return {
        name: _sharded(jax.vmap(f, in_axes=(0, None, None)), mesh)
        for name, f in (("full", full), ("sensing", sensing), ("control", control), ("motion", motion))
    }


def ablation(cfg, programs, tp, mesh) -> dict:
    """Seconds of one batched rollout of ``programs`` and of each part of the
    step (sensing: the 8 ray casts; control: the decoded GEP program; motion:
    kinematics and the swept-disc collision test) run alone for as many
    steps; bookkeeping (visited-cell bits, fitness, the scan) is the rest."""
    times = {}
    for name, fn in _part_loops(cfg.spec(), _task.n_steps(cfg), mesh).items():
        times[name], _ = _time(fn, programs, tp.room, tp.sim, repeat=2)
    full = times["full"]
    shares = {p: min(1.0, times[p] / full) for p in ("sensing", "control", "motion")}
    shares["bookkeeping"] = max(0.0, 1.0 - sum(shares.values()))
    return {
        "rollout_s": full,
        "share": {k: round(v, 3) for k, v in shares.items()},
        "ablated_s": {k: round(v, 4) for k, v in times.items()},
    }


def reference_speed(cfg, genes, weights, room_name: str, n_robots: int, ep) -> float:
    """Robot-steps per second of the plain reference on ``n_robots`` of the
    population (NumPy simulator + plain-Python Karva evaluator)."""
    from sims.wallfollow import SimError, load_room, reference

    spec = cfg.spec()
    try:
        room = load_room(room_name)
    except SimError as e:
        raise UserError("room", str(e)) from None
    arity = {f.name: f.arity for f in spec.functions}
    ops = {f.name: f.op for f in spec.functions}
    acts = {f.name: f.activation for f in spec.functions if f.activation}
    act_name = ("linear", "ramp", "logistic", "hyperbolic", "step")[int(ep.activation)]
    steps = 0
    t = time.perf_counter()
    for i in range(n_robots):
        ind = Population(genes[i], weights[i])
        toks = [tuple(g.split()) if " " in g else g for g in karva.to_karva(spec, ind)]

        def controller(readings, toks=toks, ind=ind):
            inputs = dict(zip(spec.terminals, map(float, readings)))
            return tuple(
                reference_evaluate(
                    toks[g],
                    head=spec.head,
                    arity=arity,
                    inputs=inputs,
                    weights=list(map(float, ind.weights[g])) if spec.neural else None,
                    activation=act_name,
                    threshold=spec.fixed_threshold if not spec.has_dt else None,
                    ops=ops,
                    activations=acts or None,
                    weight_order=spec.weight_order,
                )
                for g in range(spec.n_genes)
            )

        reference.run(room, controller, _task.n_steps(cfg))
        steps += _task.n_steps(cfg)
    return steps / (time.perf_counter() - t)
