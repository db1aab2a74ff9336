"""Batched sweeps: many variants x rooms x seeded runs of a config as one
compiled, device-sharded program.

A sweep's variants (``config.expand_variants``) are grouped by their static
fields (``config.group_variants``).  Inside a group every variant has the same
array shapes, so variant, room and run become ONE flat batch axis ``B = V x
R x runs`` of independent evolutionary runs: the traced parameters
(activation, scaling, rates, penalties, room arrays) and the PRNG keys ride
along that axis, ``vmap`` turns it into vectorised code, and ``shard_map``
splits it over every device (the two host devices of a 2-core CPU, every GPU
of a machine, every device of every process under ``jax.distributed``).
Groups with different shapes (moGEP beside GEP-NN, the mixed set) are
separate compiled programs, run one after the other, transparently.

One big run: a program with fewer runs than accelerators (``shard="auto"``;
``shard="population"`` on any devices) splits the population instead: every device holds
the whole batch, breeds the whole population (selection and variation,
cheap beside the rollouts) and evaluates its share of the individuals; the
fitness is gathered back before selection.  Both layouts compute the same
values, bit for bit (tested), so the choice changes speed only.

Seeding: run ``r`` of a variant with seed ``s`` starts from
``evolve.run_key(s, r)`` and from nothing else, so a run gives the same
result alone, in any sweep, on any number of devices.

The host wakes only between chunks of ``cfg.chunk`` generations (a
``lax.scan``): progress bar, checkpoint.  A chunk has a fixed length (one
compile); the last one masks the generations past the end.  The initial
population is generated unevaluated (``evolve.init``) and the
first step of the first chunk evaluates it, so the rollout is compiled once
per program.

Nothing is lost: the results folder is checked before anything compiles,
locked while it is written, written atomically and never replaced by the
results of another config without ``overwrite=True``; checkpoints
(:mod:`gepjax.experiments.checkpoint`) resume bit-exactly.  :func:`sweep`
documents the rules.
"""

from __future__ import annotations

import contextlib
import dataclasses
import functools
import json
import math
import os
import pathlib
import platform
import time
import warnings
from typing import Any, Sequence

import jax
import jax.numpy as jnp
import numpy as np
from jax.sharding import Mesh, NamedSharding, PartitionSpec as P

from gepjax import evolve, karva
from gepjax.errors import UserError
from gepjax.experiments import build, safeio
from gepjax.experiments import checkpoint as ckpt
from gepjax.experiments.config import Config, ConfigError, Variant, expand_variants, group_variants, load_config
from gepjax.experiments.names import safe_name
from gepjax.experiments.results import SweepResult
from gepjax.operators import DEFAULT_LENGTHS
from gepjax.experiments.results import success_from_history
from gepjax.task import success_level

AXIS = "batch"


# --------------------------------------------------------------------------
# Devices


def make_mesh(devices: Sequence[jax.Device] | None = None) -> Mesh:
    """A 1-D mesh over ``devices`` (default: every device of every process)."""
    devs = list(jax.devices() if devices is None else devices)
    return Mesh(np.array(devs), (AXIS,))


SHARD_MODES = ("auto", "runs", "population")


def _to_global(tree, mesh: Mesh, spec=P(AXIS)):
    """Host numpy leaves with a leading batch axis -> arrays sharded over the
    mesh (``spec``; ``P()``: replicated).  Works with several processes:
    each supplies its own shards."""
    sharding = NamedSharding(mesh, spec)

    def put(x):
        x = np.asarray(x)
        return jax.make_array_from_callback(x.shape, sharding, lambda idx: x[idx])

    return jax.tree.map(put, tree)


def _to_host(tree):
    """Sharded arrays -> full numpy arrays on every process."""
    if jax.process_count() > 1:
        from jax.experimental import multihost_utils

        return jax.tree.map(lambda x: np.asarray(multihost_utils.process_allgather(x, tiled=True)), tree)
    return jax.tree.map(np.asarray, tree)


# --------------------------------------------------------------------------
# One group = one compiled program


@dataclasses.dataclass(frozen=True)
class _Static:
    spec: Any
    task: Any
    pop_size: int
    elitism: int
    chunk: int
    lengths: Any = DEFAULT_LENGTHS
    shard: str = "runs"  # "runs": the batch axis over the devices; "population": each run's individuals
    block: int = 0  # runs of a device vectorised together (_run_block); 0: all of them


@functools.lru_cache(maxsize=None)
def _programs(st: _Static, mesh: Mesh):
    """The jitted, sharded ``init`` and ``chunk`` functions of a group
    (cached: a second sweep with the same shapes compiles nothing)."""
    spec, task = st.spec, st.task
    whole = NamedSharding(mesh, P())
    pop_sharding = (NamedSharding(mesh, P(AXIS)), whole) if st.shard == "population" else None

    def init_one(key_data):
        return evolve._init(jax.random.wrap_key_data(key_data), spec, st.pop_size)

    def chunk_one(state, params, n_active):
        def body(s, i):
            new, m = evolve._step(s, spec, task, params, st.elitism, st.lengths, pop_sharding)
            keep = i < n_active
            s = jax.tree.map(lambda a, b: jnp.where(keep, a, b), new, s)
            return s, (m.best, m.mean)

        return jax.lax.scan(body, state, jnp.arange(st.chunk))

    if pop_sharding is not None:  # the whole batch on every device; the evaluation split (evolve._step)
        init_fn = jax.jit(jax.vmap(init_one), out_shardings=whole)
        chunk_fn = jax.jit(jax.vmap(chunk_one, in_axes=(0, 0, None)), in_shardings=(whole, whole, whole),
                           out_shardings=whole, donate_argnums=(0,))
        return init_fn, chunk_fn
    spec_b = P(AXIS)

    def chunk_all(states, params, n_active):  # n_active: one scalar for every run
        return in_blocks(lambda s, p: chunk_one(s, p, n_active), st.block)(states, params)

    init_fn = jax.jit(
        jax.shard_map(jax.vmap(init_one), mesh=mesh, in_specs=spec_b, out_specs=spec_b, check_vma=False)
    )
    chunk_fn = jax.jit(
        jax.shard_map(
            chunk_all,
            mesh=mesh,
            in_specs=(spec_b, spec_b, P()),
            out_specs=spec_b,
            check_vma=False,
        ),
        donate_argnums=(0,),
    )
    return init_fn, chunk_fn


def in_blocks(f, block: int):
    """``jax.vmap(f)`` over the leading axis of every argument, computed in
    blocks of ``block`` rows one after the other (``lax.map`` over vmapped
    blocks; 0: all rows at once).  The rows must be a multiple of ``block``
    (:func:`_prepare_group` pads them).  See :data:`BLOCK_INDIVIDUALS`."""
    many = jax.vmap(f)
    if not block:
        return many

    def blocked(*args):
        B = jax.tree.leaves(args)[0].shape[0]
        # Explicit shapes: moGEP's weights have size 0, where reshape cannot infer an axis.
        split = lambda x: x.reshape((B // block, block) + x.shape[1:])  # noqa: E731
        out = jax.lax.map(lambda a: many(*a), jax.tree.map(split, args))
        return jax.tree.map(lambda x: x.reshape((B,) + x.shape[2:]), out)

    return blocked


def _stack(trees):
    return jax.tree.map(lambda *xs: np.stack([np.asarray(x) for x in xs]), *trees)


@dataclasses.dataclass
class _GroupRun:
    """Host-side bookkeeping of one group: instances are (variant, room, run)
    in C order, padded to a multiple of the device count (times the block
    of runs, :func:`_run_block`)."""

    variants: list[Variant]
    rooms: list[str]
    runs: int
    n_real: int
    params: Any  # host pytree (B, ...)
    key_data: np.ndarray  # (B, 2) uint32
    max_fitness: np.ndarray  # (R,)
    success_level: np.ndarray  # (B,)


def _prepare_group(variants: list[Variant], multiple: int) -> _GroupRun:
    c0 = variants[0].config
    names = [i.name for i in build.instances(c0)]  # the room axis: the problem's instances, not cfg.rooms
    R, K = len(names), c0.runs
    params, keys, level = [], [], []
    task = build.build_task(c0, group=[v.config for v in variants])
    run_keys = {}  # seed -> (K, 2) key data of runs 0 .. K-1, one vmapped call (bit for bit run_key)
    for v in variants:
        c = v.config
        insts = build.instances(c)  # per variant: penalties are sweepable
        max_fit = np.array([i.max_fitness for i in insts], np.float64)
        if c.seed not in run_keys:
            run_keys[c.seed] = np.asarray(jax.random.key_data(evolve.run_keys(c.seed, K)))
        for r in range(R):
            params.append(build.evolve_params(c, insts[r].params))
            keys.append(run_keys[c.seed])
            level.append(np.full(K, success_level(task, max_fit[r])))
    # One parameter set per (variant, room), repeated over its runs.
    stacked = jax.tree.map(lambda x: np.repeat(x, K, axis=0), _stack(params))
    keys, level = np.concatenate(keys), np.concatenate(level)
    n_real = len(keys)
    pad = (-n_real) % multiple
    if pad:
        stacked = jax.tree.map(lambda x: np.concatenate([x, np.repeat(x[-1:], pad, axis=0)]), stacked)
        keys = np.concatenate([keys, np.repeat(keys[-1:], pad, axis=0)])
        level = np.concatenate([level, np.repeat(level[-1:], pad)])
    return _GroupRun(variants, names, K, n_real, stacked, keys, max_fit, level)


# --------------------------------------------------------------------------
# The sweep


def resolve(config, overrides: Sequence[str] = (), **axes) -> Config:
    """A :class:`Config` from a path, mapping or Config, with ``--set``-style
    overrides and keyword axes (``activation=["ramp", "linear"]``).

    Args:
        config: a TOML path, a mapping or a :class:`Config`.
        overrides: ``"key=value"`` strings, as ``--set`` takes them.
        **axes: field -> value or list of values (a sweep axis).

    Returns:
        The validated :class:`Config`.
    """
    from gepjax.experiments.config import apply_overrides

    cfg = config if isinstance(config, Config) else load_config(config)
    if overrides:
        cfg = apply_overrides(cfg, overrides)
    if axes:
        # Through apply_overrides, so that an axis a [[variants]] table also
        # sets is reported (the variant keeps its own value) instead of lost.
        cfg = apply_overrides(cfg, [f"{k}={_toml_literal(v)}" for k, v in axes.items()])
    return cfg


def _toml_literal(v) -> str:
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_toml_literal(x) for x in v) + "]"
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, str):
        return json.dumps(v)
    if v is None:
        return '"none"'
    return repr(v)


def validate(variants: Sequence[Variant]) -> None:
    """Build every variant's traced parameters once on the host, so that a
    bad value (a ramp eps above lambda, an unknown room, a wrong terminal
    count) stops the sweep before anything compiles, with an error that
    names the field.

    Args:
        variants: the expanded variants of a config.

    Raises:
        ConfigError: naming the field and the variant.
    """
    for v in variants:
        try:
            insts = build.instances(v.config)
            build.evolve_params(v.config, insts[0].params)
            build.build_task(v.config)
        except ConfigError as e:
            raise ConfigError(e.key, f"{e.message} (variant {v.label!r})") from None
    for field, labels in (("variants", [v.label for v in variants]), ("rooms", [i.name for i in build.instances(variants[0].config)])):
        seen: dict[str, str] = {}
        for label in labels:
            other = seen.setdefault(safe_name(label), label)
            if other != label:
                raise ConfigError(field, f"{other!r} and {label!r} give the same file name "
                                  f"{safe_name(label)!r}; rename one")


# Seconds above which a sweep without checkpoints is warned about.
LONG_SWEEP_S = 600.0


def _comparable(cfg: Config) -> dict:
    d = cfg.to_dict()
    for k in ckpt.RESUMABLE_FIELDS:
        d.pop(k, None)
    return d


def _check_results_folder(out: pathlib.Path, cfg: Config, overwrite: bool) -> None:
    """Refuse to replace the results of another config (or of more
    generations of this one) unless ``overwrite``."""
    old = out / "config.toml"
    if overwrite or not (old.exists() or (out / "summary.json").exists()):
        return
    how = "pass overwrite=True (--overwrite) to replace them, or choose another folder"
    try:
        from gepjax.experiments.config import loads_config

        prev = loads_config(old.read_text(encoding="utf-8"))
    except Exception:  # missing, unreadable or from another gepjax: not this config
        raise UserError("out", f"{out} holds results of another config; {how}") from None
    a, b = _comparable(prev), _comparable(cfg)
    for key in list(b) + [k for k in a if k not in b]:
        if a.get(key) != b.get(key):
            shown = "a different [[variants]] list" if key == "variants" else f"{key} = {a.get(key)!r}, not {b.get(key)!r}"
            raise UserError("out", f"{out} holds results of another config ({shown}); {how}")
    if prev.generations > cfg.generations:
        raise UserError("out", f"{out} holds {prev.generations} generations of this config, more than generations = "
                        f"{cfg.generations}; set generations >= {prev.generations}, or {how}")


def _mesh_of(devices) -> Mesh:
    if devices is not None:
        devices = list(devices)
        if not devices:
            raise UserError("devices", "is empty; give at least one device (default: all of them)")
        if len({d.id for d in devices}) != len(devices):
            raise UserError("devices", f"names a device twice: {[str(d) for d in devices]}")
    return make_mesh(devices)


def sweep(
    config,
    *,
    overrides: Sequence[str] = (),
    out: str | os.PathLike | None = None,
    progress: bool = True,
    checkpoint_dir: str | os.PathLike | None = None,
    devices: Sequence[jax.Device] | None = None,
    report: bool = False,
    unroll: int = 1,
    overwrite: bool = False,
    shard: str = "auto",
    **axes,
) -> SweepResult:
    """Run every variant x room x run of a config.

    Everything that can be checked is checked before anything compiles:
    the values (:func:`validate`: rooms and map files load, labels give
    distinct file names), the output and checkpoint folders (created; not a
    file, not under a file, writable), the devices, the lock, the results
    already in ``out`` and the checkpoints' compatibility.

    Results folder: ``out`` receives ``config.toml``, ``history.csv``,
    ``summary.json``, ``success.*``, ``best_chromosomes.*``,
    ``best_<variant>.npz`` (each written atomically; byte-identical for two
    runs of the same config) and ``run.json`` (wall and compile times, date,
    machine, devices, processes, ``resumed_from``: what differs between
    runs).  A folder that holds the results of another config, or of more
    generations of this one, is refused unless ``overwrite=True``; the same
    config with as many or more generations is rerun or resumed in place.

    Lock: while a sweep writes ``out`` (and ``checkpoint_dir``), the folder
    holds ``.lock`` (host and pid); a second sweep into it is refused.  The
    lock is removed at the end, also on an exception or Ctrl-C; a lock left
    by a killed process of this host is taken over with one warning.

    Checkpoints (every process of a multi-process sweep names the same
    folder and writes its own shards): with ``cfg.checkpoint_every > 0`` every run's
    state and history are saved to ``checkpoint_dir`` (default
    ``<out>/checkpoints``) at the first chunk boundary at least
    ``checkpoint_every`` generations after the last save, and at the end
    (see :mod:`gepjax.experiments.checkpoint`).  A rerun of the same
    command resumes from the newest intact checkpoint, bit-exactly (the
    result equals an uninterrupted run's); a damaged newest checkpoint is
    skipped with a one-line warning.  Resuming accepts a changed
    ``generations`` (and ``checkpoint_every``): more generations extend the
    run; fewer resume from a kept checkpoint at or below the new count, and
    when every checkpoint is past it the sweep is refused, naming the
    generation it holds (the shorter run's history is the first rows of the
    longer one's).  Any other difference (a rate, the seed, the runs, the
    rooms or their map files, the gepjax, JAX or random-stream version) is
    refused with a :class:`ConfigError` naming the field; ``overwrite=True``
    discards such checkpoints and starts afresh.

    Without checkpoints, a sweep whose first chunk predicts more than
    ``LONG_SWEEP_S`` (10 minutes) in all gives one warning: the estimate is
    the first chunk's measured seconds per generation and run, times the
    generations and the runs of every program.

    Args:
        config: a TOML path, a mapping or a :class:`Config`.
        overrides: ``"key=value"`` overrides (``--set``).
        out: the results folder (written by process 0), or ``None``.
        progress: show a progress bar per compiled program.
        checkpoint_dir: the checkpoint folder (default ``<out>/checkpoints``
            when ``checkpoint_every > 0``).
        devices: the devices to shard over (default: all).
        report: also write the report (tables, figures, statistics) to ``out``.
        unroll: the rollout's scan unroll (speed only).
        overwrite: replace results and checkpoints of another config in
            ``out`` / ``checkpoint_dir`` instead of refusing.
        shard: how a program is split over the devices: ``"runs"`` (its
            variants x rooms x runs), ``"population"`` (each run's
            individuals: one big run; the population must be a multiple of
            the device count) or ``"auto"`` (population when a program has
            fewer runs than devices and they are accelerators, not CPU host
            devices).  The results do not depend on it.
        **axes: list-valued overrides that become vmapped sweep axes, e.g.
            ``sweep(cfg, activation=["linear", "ramp", "logistic"])``.

    Returns:
        The labelled :class:`SweepResult` (``meta`` holds what ``run.json``
        holds).

    Raises:
        ConfigError: a bad value, or a checkpoint that cannot be resumed.
        UserError: a bad ``out``, ``checkpoint_dir``, ``devices`` or ``shard``, a locked
            folder, or results of another config in ``out``.
    """
    cfg = resolve(config, overrides, **axes)
    variants = expand_variants(cfg)
    validate(variants)
    c_first = variants[0].config
    every = c_first.checkpoint_every
    if every > 0 and checkpoint_dir is None and out is not None:
        checkpoint_dir = pathlib.Path(out) / "checkpoints"
    if every == 0:
        checkpoint_dir = None
    else:
        ckpt.check_shared_folder(checkpoint_dir)
    mesh = _mesh_of(devices)
    if shard not in SHARD_MODES:
        raise UserError("shard", f"must be one of {', '.join(SHARD_MODES)}, not {shard!r}")
    modes = [_group_mode(shard, [variants[i] for i in idx], mesh.devices.size)  # before anything compiles
             for idx in group_variants(variants)]
    writer = jax.process_index() == 0
    with contextlib.ExitStack() as locks:
        if out is not None and writer:
            out = safeio.check_writable_folder(out, "out")
            locks.enter_context(safeio.FolderLock(out, "out"))
            _check_results_folder(out, cfg, overwrite)
        if checkpoint_dir is not None:
            checkpoint_dir = safeio.check_writable_folder(checkpoint_dir, "checkpoint_dir")
            inside = out is not None and writer and (out.resolve() == checkpoint_dir.resolve()
                                                     or out.resolve() in checkpoint_dir.resolve().parents)
            if not inside and writer:  # one lock for the processes of a sweep, which share the folder
                locks.enter_context(safeio.FolderLock(checkpoint_dir, "checkpoint_dir"))
        return _sweep(cfg, variants, mesh, out if writer else None, checkpoint_dir, progress, report, unroll, overwrite,
                      modes)


def _shard_mode(shard: str, n_runs: int, pop_size: int, n_dev: int, platform: str | None = None) -> str:
    """The layout of one program (see :func:`sweep`'s ``shard``).  ``auto``
    splits the population only on accelerators: XLA:CPU host devices share
    the machine's cores, and one of them already keeps 1.6-1.8 of a 2-core
    machine's cores busy on a 20 000-individual run, so the split
    gained 1.0-1.3x there (``benchmarks/population_shard.py``, README)."""
    if n_dev == 1:
        return "runs"
    if shard == "auto":
        platform = platform or jax.default_backend()
        return "population" if platform != "cpu" and n_runs < n_dev and pop_size % n_dev == 0 else "runs"
    if shard == "population" and pop_size % n_dev:
        raise UserError("shard", f"'population' splits each run's {pop_size} individuals over {n_dev} devices: "
                        f"set population to a multiple of {n_dev}, or use shard 'runs'")
    return shard


# XLA:CPU: a device's runs are vectorised in blocks of about this many
# individuals, one block after the other, so that a block's populations and
# the operators' draws stay in the core's 2 MiB of L2 cache through every
# generation of a chunk; with all 5 000 runs of a device at once each
# operator streams them through memory.  Ferreira's XOR (population 30,
# 10 000 runs over 2 devices, ``benchmarks/xor_throughput.py``): 14.5-14.9
# us per run-generation at once; blocks of 50, 100, 125, 250, 500, 1000
# runs: 12.1, 11.9, 11.5, 11.3, 12.7, 12.9 us.  Results are the same bit for
# bit (each run is its own computation).  Accelerators take every run at once.
BLOCK_INDIVIDUALS = 4096


def _run_block(n_runs: int, pop_size: int, n_dev: int, mode: str, platform: str | None = None) -> int:
    """Runs per block of one program's device (0: every run at once), for
    ``n_runs`` runs of ``pop_size`` split over ``n_dev`` devices in layout
    ``mode``: blocks of equal size, about :data:`BLOCK_INDIVIDUALS`
    individuals, on XLA:CPU only."""
    platform = platform or jax.default_backend()
    per_device = -(-n_runs // n_dev)
    target = max(1, BLOCK_INDIVIDUALS // max(pop_size, 1))
    if mode != "runs" or platform != "cpu" or BLOCK_INDIVIDUALS <= 0 or per_device <= target:
        return 0
    n_blocks = -(-per_device // target)
    return -(-per_device // n_blocks)


def _group_runs(gv: list) -> int:
    """The runs of the program of variants ``gv``: every variant's runs in
    every room set."""
    c = gv[0].config
    return len(gv) * len(build.instances(c)) * c.runs


def _group_mode(shard: str, gv: list, n_dev: int) -> str:
    """:func:`_shard_mode` of the program of variants ``gv``."""
    return _shard_mode(shard, _group_runs(gv), gv[0].config.population, n_dev)


def _sweep(cfg, variants, mesh, out, checkpoint_dir, progress, report, unroll, overwrite, modes) -> SweepResult:
    """:func:`sweep` after its checks; ``modes``: each program's layout
    (:func:`_shard_mode`), in :func:`group_variants` order."""
    n_dev = mesh.devices.size
    t0 = time.perf_counter()
    c_first = variants[0].config
    G = c_first.generations
    groups = group_variants(variants)
    V, K = len(variants), c_first.runs
    # Host work first, for every program: parameters, fingerprints and the
    # checkpoint to resume (a refusal comes before anything compiles).
    plans = []
    for gi, idx in enumerate(groups):
        gv = [variants[i] for i in idx]
        mode = modes[gi]
        block = _run_block(_group_runs(gv), gv[0].config.population, n_dev, mode, mesh.devices.flat[0].platform)
        g = _prepare_group(gv, n_dev * max(block, 1) if mode == "runs" else 1)
        fp = ckpt.fingerprint([v.config for v in gv], [v.label for v in gv], g.n_real,
                              jax.tree.map(lambda x: np.asarray(x)[: g.n_real], g.params))
        store = restored = None
        if checkpoint_dir is not None:
            store = ckpt.GroupCheckpoints(pathlib.Path(checkpoint_dir) / f"group{gi}", c_first.checkpoint_keep,
                                          async_save=True)
            store.remove_temporaries()
            restored = store.resume_point(G, fp, overwrite, _restore_sharding(mesh, mode))
        plans.append((idx, gv, g, fp, store, restored, block))
    rooms = plans[0][2].rooms
    R = len(rooms)
    best = np.zeros((V, R, K, G))
    mean = np.zeros((V, R, K, G))
    karvas = [[[""] * K for _ in range(R)] for _ in range(V)]
    exprs = [[[""] * K for _ in range(R)] for _ in range(V)]
    best_arrays: dict[str, dict[str, np.ndarray]] = {}
    compile_s = []
    resumed = []  # per program: the generation a checkpoint resumed it from (0 = fresh)
    max_fit = None
    total_runs = sum(len(p[2].key_data) for p in plans)
    timing = _LongSweepWarning(c_first.checkpoint_every, total_runs, G)
    for gi, (idx, gv, g, fp, store, restored, block) in enumerate(plans):
        max_fit = g.max_fitness
        c0 = gv[0].config
        st = _Static(c0.spec(), build.build_task(c0, unroll, [v.config for v in gv]), c0.population, c0.elitism,
                     c0.chunk, c0.lengths(), modes[gi], block)
        try:
            h_best, h_mean, states, start, cs = _run_group(st, mesh, g, c0, progress, store, fp, restored,
                                                           f"[{gi + 1}/{len(groups)}] {gv[0].label}", timing)
        finally:
            if store is not None:
                store.close()  # waits for a background save: the last checkpoint is on disk, also after an error
        resumed.append(start)
        compile_s.append(cs)
        h_best = h_best[: g.n_real].reshape(len(gv), R, K, G)
        h_mean = h_mean[: g.n_real].reshape(len(gv), R, K, G)
        host = _to_host((states.best_genes, states.best_weights))
        bg = host[0][: g.n_real].reshape(len(gv), R, K, *host[0].shape[1:])
        bw = host[1][: g.n_real].reshape(len(gv), R, K, *host[1].shape[1:])
        for j, vi in enumerate(idx):
            best[vi], mean[vi] = h_best[j], h_mean[j]
            c = variants[vi].config
            spec = c.spec()
            ep = build.eval_params_of(c)
            best_arrays[variants[vi].label] = {"genes": bg[j], "weights": bw[j]}
            flat_g, flat_w = bg[j].reshape(R * K, *bg.shape[3:]), bw[j].reshape(R * K, *bw.shape[3:])
            texts = karva.to_expressions(spec, flat_g, flat_w, ep)  # one decode for every run
            genes_text = karva.to_karvas(spec, flat_g)
            for r in range(R):
                for k in range(K):
                    karvas[vi][r][k] = " | ".join(genes_text[r * K + k])
                    exprs[vi][r][k] = " | ".join(texts[r * K + k])
    wall = time.perf_counter() - t0
    task0 = build.build_task(c_first)
    level = np.array([[success_level(task0, m) for m in max_fit] for v in variants])  # (V, R)
    success, first = success_from_history(best, max_fit, level)
    import gepjax

    meta = {
        "wall_s": round(wall, 3),
        "wall_time_s": round(wall, 1),
        "date": time.strftime("%Y-%m-%d %H:%M"),
        "device": f"{mesh.devices.flat[0].device_kind} x{n_dev}",
        "resumed_from": resumed,
        "compile_s": [round(c, 3) for c in compile_s],
        "programs": len(groups),
        "shard": modes,
        "run_block": [p[6] for p in plans],
        "devices": [str(d) for d in mesh.devices.flat],
        "device_kind": mesh.devices.flat[0].device_kind,
        "processes": jax.process_count(),
        "machine": platform.node(),
        "robot_steps": int(V * R * K * G * cfg.population * c_first.problem.work(c_first)),
        "gepjax": gepjax.__version__,
        "jax": jax.__version__,
        "checkpoint_dir": None if checkpoint_dir is None else str(checkpoint_dir),
    }
    result = SweepResult(
        variants=[v.label for v in variants],
        rooms=list(rooms),
        best_fitness=best,
        mean_fitness=mean,
        max_fitness=max_fit,
        success=success,
        first_success=first,
        best_karva=karvas,
        best_expression=exprs,
        config_toml=cfg.to_toml(),
        meta=meta,
    )
    result.best_arrays = best_arrays  # for trajectories; saved as best_<variant>.npz
    if out is not None:
        save(result, out, report=report)
    return result


def save(result: SweepResult, out, report: bool = False) -> pathlib.Path:
    """Write the results folder: :meth:`SweepResult.save`, the best
    chromosomes as arrays (``best_<variant>.npz``, byte-reproducible; stale
    ones of variants no longer in the result are removed) and, with
    ``report``, the report.  Every file is written atomically.

    Args:
        result: the result (its ``best_arrays`` attribute, if any, holds
            variant label -> ``{"genes", "weights"}``).
        out: the results folder.
        report: also write the report.

    Returns:
        The folder as a :class:`pathlib.Path`.
    """
    out = pathlib.Path(out)
    result.save(out)
    arrays = getattr(result, "best_arrays", {})
    names = {f"best_{safe_name(label)}.npz" for label in arrays}
    for label, arrs in arrays.items():
        safeio.atomic_save_npz(out / f"best_{safe_name(label)}.npz", **arrs)
    if arrays:
        for p in out.glob("best_*.npz"):
            if p.name not in names:
                p.unlink()
    if report:
        from gepjax.experiments import report as rep

        rep.report(out)
    return out


class _LongSweepWarning:
    """Warns once when the first chunk predicts a long sweep without
    checkpoints (see :func:`sweep`)."""

    def __init__(self, checkpoint_every: int, total_runs: int, generations: int):
        self.active = checkpoint_every == 0
        self.total_runs, self.generations = total_runs, generations

    def chunk_done(self, seconds: float, n_generations: int, runs: int) -> None:
        if not self.active:
            return
        self.active = False
        estimate = seconds / (n_generations * runs) * self.generations * self.total_runs
        if estimate > LONG_SWEEP_S:
            warnings.warn(f"this sweep will take about {estimate / 60:.0f} min (from its first chunk) and "
                          "checkpoint_every = 0: an interruption loses it all; set checkpoint_every "
                          "(e.g. equal to chunk) to be able to resume", stacklevel=4)


_COMPILED: dict = {}


def _compiled_chunk(st: _Static, mesh: Mesh, chunk_fn, states, params):
    """The compiled chunk program for these shapes and the seconds its
    compile took (0 when reused from an earlier sweep in this process)."""
    shapes = jax.tree.map(lambda x: (x.shape, x.dtype), (states, params))
    key = (st, mesh, jax.tree.structure((states, params)), tuple(jax.tree.leaves(shapes)))
    if key not in _COMPILED:
        t = time.perf_counter()
        _COMPILED[key] = chunk_fn.lower(states, params, jnp.asarray(0, jnp.int32)).compile()
        return _COMPILED[key], time.perf_counter() - t
    return _COMPILED[key], 0.0


def _restore_sharding(mesh: Mesh, mode: str):
    """Where orbax restores a checkpoint's arrays: the state split over the
    devices as the program holds it (each process reads its own shards),
    replicated when its batch does not split (another device count); the
    history as numpy."""
    split, whole = NamedSharding(mesh, P(AXIS)), NamedSharding(mesh, P())

    def sharding(name: str, shape: tuple):
        if not name.startswith("state/"):
            return None
        return split if mode == "runs" and shape[0] % mesh.devices.size == 0 and math.prod(shape) else whole

    return sharding


def _restore(restored: ckpt.Restored, g: _GroupRun, G: int, fresh):
    """The states and the (B, G) histories of a checkpoint; ``fresh``: an
    initial state (key as key data), whose shapes and shardings it takes
    (XLA replicates zero-size arrays, e.g. moGEP's weights)."""
    B, done = len(g.key_data), restored.step
    saved = ckpt.state_from_arrays(restored.arrays)
    fits = jax.tree.map(lambda a, s: a.shape[1:] == s.shape[1:] and a.dtype == s.dtype and len(a) >= g.n_real,
                        saved, fresh)
    if not all(jax.tree.leaves(fits)) or restored.arrays["best"].shape != (g.n_real, done):
        raise ConfigError("checkpoint_every", f"the checkpoint at generation {done} of {g.variants[0].label!r} does "
                          "not fit this program's shapes; start afresh in another folder or with overwrite=True")
    h_best, h_mean = np.zeros((B, G)), np.zeros((B, G))
    h_best[:, :done] = ckpt.pad(restored.arrays["best"], B)
    h_mean[:, :done] = ckpt.pad(restored.arrays["mean"], B)
    states = jax.tree.map(lambda a, like: ckpt.fit_rows(a, like, g.n_real), saved, fresh)
    return states._replace(key=jax.random.wrap_key_data(states.key)), h_best, h_mean


def _key_data(states):
    return states._replace(key=jax.random.key_data(states.key))


def _run_group(st: _Static, mesh: Mesh, g: _GroupRun, cfg: Config, progress: bool, store, fp, restored, desc: str,
               timing: _LongSweepWarning):
    init_fn, chunk_fn = _programs(st, mesh)
    B, G, C = len(g.key_data), cfg.generations, st.chunk
    layout = P(AXIS) if st.shard == "runs" else P()
    params = _to_global(g.params, mesh, layout)
    keys = _to_global(g.key_data, mesh, layout)
    if restored is not None:
        states, h_best, h_mean = _restore(restored, g, G, _key_data(init_fn(keys)))
        done = restored.step
    else:
        states, done = init_fn(keys), 0
        h_best, h_mean = np.zeros((B, G)), np.zeros((B, G))
    chunk_c, compile_s = _compiled_chunk(st, mesh, chunk_fn, states, params)
    start = done
    bar = None
    if progress and jax.process_index() == 0:
        from tqdm.auto import tqdm

        bar = tqdm(total=G, initial=done, desc=desc, unit="gen", leave=True)
    last_ckpt = done
    while done < G:
        n = min(C, G - done)
        t = time.perf_counter()
        states, (b, m) = chunk_c(states, params, jnp.asarray(n, jnp.int32))
        b, m = _to_host((b, m))
        timing.chunk_done(time.perf_counter() - t, n, B)
        h_best[:, done:done + n], h_mean[:, done:done + n] = b[:, :n], m[:, :n]
        done += n
        if bar is not None:
            so_far = h_best[: g.n_real, :done].max(axis=1)
            ok = int(np.sum(so_far >= g.success_level[: g.n_real]))
            bar.set_postfix(best=f"{so_far.max():.1f}", succeeded=f"{ok}/{g.n_real}")
            bar.update(n)
        if store is not None and (done - last_ckpt >= cfg.checkpoint_every or done == G):
            # The sharded state as it is (each process saves its shards), written while the next chunk runs.
            arrays = ckpt.state_arrays(_key_data(states))
            arrays["best"], arrays["mean"] = h_best[: g.n_real, :done], h_mean[: g.n_real, :done]
            store.save(done, arrays, fp)
            last_ckpt = done
    if bar is not None:
        bar.close()
    return h_best, h_mean, states, start, compile_s
