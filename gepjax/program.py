"""Decoding (Karva, breadth-first) and evaluation of fixed-shape GEP and GEP-NN
chromosomes: paper section II (translation, open reading frames), section III
(equation 2, weights and thresholds from Dw/Dt) and docs/design.md.

Abbreviations: ``h`` head length, ``n`` largest arity, ``E = h + t`` the
K-expression length (head + tail), ``T`` number of terminals, ``G`` genes,
``P`` programs (population or robots), ``ORF`` open reading frame, ``Dw``/``Dt``
weight/threshold domains.

Two stages, because they run at very different rates:

``decode`` (once per individual per generation) turns one integer chromosome
into a :class:`Program`; everything that depends only on the genome is
precomputed there.  The first child of ORF node ``i`` is at ``1 + sum(arity[j]
for j < i)`` (a prefix sum, docs/design.md), levels are the fixed points
of the same prefix sum, and Dw/Dt are consumed by ranks computed from pairwise
comparisons, so no Python object is built per tree and a whole population
decodes in one vmapped call.

``apply`` (once per input vector: every simulator step of every robot) is the
hot path.  Only head positions can hold functions and children always follow
their parent, so the head nodes are evaluated in reverse position order by a
static unroll over ``h``: node ``i`` only reads nodes ``j > i``.  A neuron
(equation 2) computes

    s_i = sum_t A[i, t] x_t + sum_{j > i} B[i, j] v_j - theta_i,   v_i = f_i(s_i)

with ``A`` (h, T) the weights of the node's terminal children summed per
terminal and ``B`` (h, h) strictly upper-triangular weights on its function
children; min-max scaling (equation 9) of a child, ``gain*f + offset``, is
folded into its parent's ``B`` and ``theta``, so only the root pays for it.
Non-neuron nodes (arithmetic, IFLTE) read child slot ``k`` by a small index
``child_idx`` in ``[0, T+h)`` (terminal ``t`` or head node ``T+j``) with a
compare-and-select chain, compute every op of the spec's function set
(static: ops outside the set cost nothing) and select the node's op.  A
terminal root is node 0 reading its terminal through the identity (a linear
neuron with unit weight, or the ``pass`` op), so a gene's value is always
``v_0``.  Everything outside the ORF has zero weights.

Layout, measured on XLA:CPU (``python -m benchmarks.bench_eval``): the evaluation
tables live in ``Program.kernel`` as one 0-d array per entry, so that a
vmapped population stores each entry as one contiguous ``(P,)`` array.
XLA:CPU vectorises elementwise code along the contiguous minor axis only;
with the tables as ``(P, G, h, T)`` arrays the same computation ran 3x slower
for neurons.  ``apply`` also ties the kernel to ``x`` in an
``optimization_barrier``: otherwise XLA hoists every per-program comparison
(``child_idx == t``, ``activation == c``) out of a rollout loop into hundreds
of loop-carried mask arrays, and the step becomes memory-bound (10x slower
for IFLTE).  Consumers should take the per-gene outputs as columns
(``out[..., g]``); carrying a ``(P, G)`` array through further elementwise
work makes XLA:CPU loop over the size-``G`` minor axis without vectorising.

Long heads (``h >= LOOP_HEAD``): the unrolled code has ``O(h * (T + h))``
operations per gene, and XLA's compile time grows with it (GEP-NN, 2 genes,
in the sweep's generation program on a 2-core CPU: about 4, 19 and 74 s more
than at h = 4 for h = 8, 16, 32).  There ``decode`` gives a
:class:`LoopKernel` and ``apply`` evaluates the head nodes in a
``lax.fori_loop`` over positions, every gene in the same loop with a carry
of its own, so the program grows with the genes times the blocks of
positions (``G * h / 8`` copies of a node update), not with ``h**2``.  Nothing is gathered (a batched gather is a
scalar loop on XLA:CPU): each node *pushes* its value into its parent.
Neurons carry ``acc`` (h,) per gene, started at ``A x - theta``; node ``i`` reads
``acc[i]`` (its children, at positions ``> i``, have pushed already),
applies its activation and adds ``edge_w * v_i`` to ``acc[parent_i]``
through a one-hot mask over ``h``; other sets carry every node's ``n``
arguments, the terminals' filled in first, and a node writes its value into
its parent's argument slot.  The loop runs in blocks of positions, each
carrying only the prefix its pushes can reach (:data:`LOOP_BLOCK`).  Under
``vmap`` over programs, from :data:`MINOR_HEAD` on, the loop runs once for
the whole batch with the programs on the minor axis (a ``custom_vmap``
rule), where each iteration's reads and updates are contiguous vectors:
1.3-2x faster from head 16 on, the outputs bit-identical.  The
work per evaluation is ``h`` node updates plus a vectorised mask over the
carried prefix per node: ``O(h**2)`` element updates at 16 per vector
instruction.  Why not ``O(h)``: reading a child or writing a parent at a
per-program position needs either that mask or a batched gather, and the
gather is the slower one at every head measured (a pull evaluator reading
children by gather: 350, 1040, 2650 ns per evaluation at h = 8, 16, 32
against 150-170, 480, 1800 for one push loop; the population as the minor
axis, in that pull evaluator, changed nothing).  Measured (``python -m
benchmarks.bench_eval``, 2000 programs, 2-core CPU, ns per head position of
the loop at h = 9, 16, 32, 64, before the programs went minor, two rounds):
GEP-NN 14-16, 18, 28, 32-34; moGEP 42, 21-23, 30-31, 41-43 (the unrolled
evaluator at h = 4: 5 and 3); now, with the programs minor from
:data:`MINOR_HEAD` on (one round): GEP-NN 14 (h = 9 keeps the plain vmap),
13, 15, 19; moGEP 20, 20, 19, 25.
Earlier, with ``--both``: unroll 5, 7, 12, 18 ns at h = 4, 8, 16, 32 and its
compile 0.4, 1.5, 2.3, 12 s against the loop's 0.3-1 s.  So the loop trades
run time for compile time: a long run with a long head may set
``LOOP_HEAD`` higher before anything is decoded.  The two evaluators agree
to float32 rounding (the sums are taken in another order).

Non-finite values: inputs and node values saturate at
``functions.SATURATION`` (2**100), so unused zero weights never multiply an
``inf`` and protected arithmetic on finite inputs never makes NaN.  A NaN
input makes every output of that program NaN (the dense weighted sums touch
every input); the robot's readings are always finite.
"""

from __future__ import annotations

import functools
import warnings
from typing import NamedTuple

import jax
import jax.numpy as jnp

from gepjax import activations as fn
from gepjax._select import lookup, take
from gepjax.genome import ACTIVATION_ID, GenomeSpec, Population, SpecError


class Kernel(NamedTuple):
    """The evaluation tables of one program, each entry a 0-d array (see the
    module docstring for why).  Flat tuples in row-major order of the index
    named after each field; only the fields of the spec's kind are filled.

    Neuron sets: ``term_w`` [g, i, t] (G*h*T) f32 weight of terminal ``t``
    into head node ``i``; ``head_w`` [g, i, j>i] (G*h*(h-1)/2) f32 weight of
    head node ``j`` into ``i`` with the child's scaling gain folded in;
    ``theta`` [g, i] f32 threshold with the children's scaling offsets
    folded in; ``activation`` [g, i] int32; ``out_gain``, ``out_offset`` [g]
    f32 the root's scaling.  Other sets: ``child_idx`` [g, i, k] (G*h*n)
    int32 in ``[0, T+h)``; ``node_op`` [g, i] int32 index into
    :func:`node_ops`.  ``ramp_lambda``, ``ramp_eps``: equation (5).
    """

    term_w: tuple = ()
    head_w: tuple = ()
    theta: tuple = ()
    activation: tuple = ()
    out_gain: tuple = ()
    out_offset: tuple = ()
    child_idx: tuple = ()
    node_op: tuple = ()
    ramp_lambda: jax.Array | float = 2.0
    ramp_eps: jax.Array | float = 1.5


class LoopKernel(NamedTuple):
    """The evaluation tables of one program whose head has :data:`LOOP_HEAD`
    positions or more, read by a loop over head positions (module
    docstring).  One array per field; ``h`` (head position) leads where
    present.

    Every head node ``i`` pushes its value into its parent: ``parent``
    (h, G) int32 (-1: none, the root or outside the ORF).  Neuron sets:
    ``edge_w`` (h, G) f32 the weight of the edge into the parent with the
    node's scaling gain folded in; ``term_w`` (T, G, h) f32 the weights of
    each node's terminal children summed per terminal (a terminal root reads
    its terminal with weight 1); ``theta`` (G, h) f32 with the children's
    scaling offsets folded in; ``activation`` (h, G) int32; ``out_gain``,
    ``out_offset`` (G,) f32 the root's scaling.  Other sets: ``slot`` (h, G)
    int32 the parent's argument slot ``parent * n + k`` (-1: none);
    ``term_slot`` (G, h, n) int32 the terminal read by argument ``k`` of node
    ``i`` (-1: a node or no argument); ``node_op`` (h, G) int32.
    ``ramp_lambda``, ``ramp_eps``: equation (5)."""

    parent: jax.Array
    edge_w: jax.Array | tuple = ()
    term_w: jax.Array | tuple = ()
    theta: jax.Array | tuple = ()
    activation: jax.Array | tuple = ()
    out_gain: jax.Array | tuple = ()
    out_offset: jax.Array | tuple = ()
    slot: jax.Array | tuple = ()
    term_slot: jax.Array | tuple = ()
    node_op: jax.Array | tuple = ()
    ramp_lambda: jax.Array | float = 2.0
    ramp_eps: jax.Array | float = 1.5


# Heads of this length or more are evaluated by a ``lax.fori_loop`` over head
# positions (LoopKernel) instead of the static unroll (Kernel), whose code,
# and XLA's compile time, grow with h**2 (numbers in the module docstring).
# Why 9: at h = 8 the unroll's generation is faster than the loop's
# (``benchmarks/head_compile.py``, 20 runs x 100 in env2, 2-core CPU, a carry
# per gene in the loop: GEP-NN 11.3-13.3 M robot-steps/s in five runs against
# 7.0-10.5 M; 1.2-1.8x in three interleaved pairs) for 2-4 s more before the
# first generation (GEP-NN 10.4-12.4 s in quiet periods of the VM; in a slow
# quarter of an hour 12.4-19.5 s against 8.2-13.1 s in six runs); at h = 9
# the GEP-NN wait was 13.2 s, too close to 15 s.
LOOP_HEAD = 9


# Heads above this get a warning before their first compile: the decoder's
# tables (parent links, weight order) grow with h**2, and its compile time
# with them (about 20 s before the first generation at h = 64 on a 2-core CPU,
# benchmarks/head_compile.py).
WARN_HEAD = 64
_WARNED: set = set()


def _warn_long_compile(spec: GenomeSpec) -> None:
    if spec.head > WARN_HEAD and spec not in _WARNED:
        _WARNED.add(spec)
        warnings.warn(f"head {spec.head} > {WARN_HEAD}: the decoder's tables grow with head**2; compiling "
                      "this genome may take minutes", stacklevel=3)


def uses_loop(spec: GenomeSpec) -> bool:
    """Whether programs of ``spec`` carry a :class:`LoopKernel` (head length
    ``>= LOOP_HEAD``) rather than the unrolled :class:`Kernel`."""
    return spec.head >= LOOP_HEAD


class Program(NamedTuple):
    """One decoded chromosome; a population of programs is the same pytree
    with a leading ``P`` axis on every leaf (``jax.vmap(decode)``).

    Structure and resolved parameters, one row per gene (for introspection,
    printing and tests; :func:`apply` reads only ``kernel``):

    - ``symbols`` (G, E) int32 head+tail symbols; ``in_orf`` (G, E) bool;
      ``orf_len`` (G,) int32; ``depth`` (G, E) int32 level of each ORF
      position (root 0, -1 outside); ``first_child`` (G, E) int32 position of
      each ORF function's first child (-1 otherwise).
    - per head position ``i`` and child slot ``k``: ``child_pos`` (G, h, n)
      int32 position of the child (-1: no such child); ``child_idx`` (G, h, n)
      int32 the child as terminal ``t`` or head node ``T+j``; ``node_op``
      (G, h) int32 index into :func:`node_ops`.
    - GEP-NN: ``child_widx`` (G, h, n) int32 weight-array index of each edge
      (-1: none); ``child_w`` (G, h, n) f32 its weight; ``theta_idx`` (G, h)
      int32 Dt index (-1: fixed threshold or not a neuron); ``theta`` (G, h)
      f32; ``activation`` (G, h) int32; ``scaled`` (G, h) bool; ``gain``,
      ``offset`` (G, h) f32 equation (9) as ``gain * f + offset``.
    - ``kernel``: :class:`Kernel`, what :func:`apply` evaluates.
    """

    symbols: jax.Array
    in_orf: jax.Array
    orf_len: jax.Array
    depth: jax.Array
    first_child: jax.Array
    child_pos: jax.Array
    child_idx: jax.Array
    node_op: jax.Array
    child_widx: jax.Array
    child_w: jax.Array
    theta_idx: jax.Array
    theta: jax.Array
    activation: jax.Array
    scaled: jax.Array
    gain: jax.Array
    offset: jax.Array
    kernel: Kernel


def _is_neural_set(spec: GenomeSpec) -> bool:
    kinds = {f.op == "neuron" for f in spec.functions}
    if len(kinds) > 1:
        raise SpecError("functions", "a set mixing neurons with plain GEP functions is not supported "
            f"(got {[f.name for f in spec.functions]})"
        )
    return kinds == {True}


def node_ops(spec: GenomeSpec) -> tuple[str, ...]:
    """The ops a head node can perform, in the order ``node_op`` indexes
    them: the distinct ops of the function set, then ``pass`` (the identity on
    child 0, which a terminal root uses)."""
    ops = []
    for f in spec.functions:
        if f.op not in ops:
            ops.append(f.op)
    return tuple(ops) + ("pass",)


def activation_candidates(spec: GenomeSpec) -> tuple[int, ...]:
    """Activation ids a node of this spec can have (static): all of them when
    some neuron takes the run's traced activation, else the fixed ones plus
    linear (a terminal root's identity)."""
    fixed = {ACTIVATION_ID[f.activation] for f in spec.functions if f.activation is not None}
    if any(f.activation is None for f in spec.functions) or not fixed:
        return tuple(range(len(ACTIVATION_ID)))
    return tuple(sorted(fixed | {fn.LINEAR}))


# Reads at a traced index from arrays up to this long are selects (a chain
# up to gepjax._select.CHAIN_MAX values, a one-hot sum beyond); longer ones
# are gathers.  A one-hot read costs the array's length per read, a gather
# about 10 ns per read: decoding 2000 programs on one device, us per
# program, at 128 -> 32 (values bit-identical): GEP-NN h = 4: 7.2 -> 1.4
# (the weight array of 100), 9: 28.7 -> 3.7, 16: 47.3 -> 14.6, 32: 135.7 ->
# 54.0, 64: 421.5 -> 257.3; moGEP h = 4: 0.3 -> 0.5, 16: 23.0 -> 5.6, 32:
# 26.5 -> 17.8, 64: 216.2 -> 176.6.
_ONE_HOT_MAX = 32


def _take(x: jax.Array, idx) -> jax.Array:
    return take(x, idx, _ONE_HOT_MAX)


_lookup = lookup


def _decode_gene(spec: GenomeSpec, gene, warr, params: fn.EvalParams) -> dict:
    """Per-gene decode (vmapped over the genes by :func:`decode`)."""
    h, n, E = spec.head, spec.max_arity, spec.expr_len
    F, T = spec.n_functions, spec.n_terminals
    neural = _is_neural_set(spec)
    pos = jnp.arange(E)

    sym = gene[:E]
    # Only head positions may hold functions (a valid genome never has one in
    # the tail; reading it as a terminal keeps every child inside the gene).
    is_fun = (sym < F) & (pos < h)
    fsym = jnp.clip(sym, 0, F - 1)
    ar = jnp.where(is_fun, _lookup(tuple(f.arity for f in spec.functions), fsym), 0)

    # Karva: the first child of node i is at 1 + sum of arities before i
    # (prefix sums as masked sums: XLA:CPU's cumulative sums are slow here).
    # Only head positions have arities, so every tail position's sum is the
    # whole head's: the sums need an (h, h) mask, not (E, E).
    hpos = jnp.arange(h)
    ar_h = ar[:h]
    fc_h = 1 + jnp.sum(jnp.where(hpos[None, :] < hpos[:, None], ar_h[None, :], 0), axis=1)
    fc_tail = 1 + jnp.sum(ar_h)  # also one past the ORF's last position when the ORF reaches the tail
    first_child = jnp.concatenate([fc_h, jnp.broadcast_to(fc_tail, (E - h,))])
    # Position p is read iff an earlier node allocated it (p < first child of
    # p); the ORF is the prefix where that holds: in the head, a prefix AND,
    # and a tail position p also needs p < fc_tail.
    head_read = jnp.all(jnp.where(hpos[None, :] <= hpos[:, None], (hpos < fc_h)[None, :], True), axis=1)
    in_orf = jnp.concatenate([head_read, head_read[h - 1] & (pos[h:] < fc_tail)])
    orf_len = jnp.sum(in_orf).astype(jnp.int32)

    # Levels: level k spans [b_k, b_{k+1}) with b_1 = 1 and b_{k+1} the
    # first-child index of position b_k (the first position level k+1 reads;
    # fc_tail for any position from h on).
    fc_ext = jnp.concatenate([fc_h, fc_tail[None]])
    bounds = [jnp.int32(1)]
    for _ in range(h - 1):
        bounds.append(_take(fc_ext, jnp.minimum(bounds[-1], h)))
    depth = sum((pos >= b).astype(jnp.int32) for b in bounds)
    depth = jnp.where(in_orf, depth, -1)

    # Child slot k of head node i is position first_child[i] + k.
    node_fun = is_fun[:h] & in_orf[:h]
    k = jnp.arange(n)
    valid = node_fun[:, None] & (k[None, :] < ar_h[:, None])  # (h, n)
    cpos = jnp.clip(fc_h[:, None] + k[None, :], 0, E - 1)
    c_fun = (cpos < h) & _take(is_fun[:h], jnp.minimum(cpos, h - 1))  # functions only in the head
    child_idx = jnp.where(c_fun, T + cpos, _take(sym, cpos) - F)
    # A terminal root is node 0 reading its own terminal (identity).
    root_term = ~is_fun[0]
    # (Masks, not .at[0, 0].set: an update-slice fused into every consumer
    # of child_idx made XLA:CPU run the decoder's loops scalar.)
    root_slot = (hpos == 0)[:, None] & (k == 0)[None, :] & root_term
    child_idx = jnp.where(root_slot, sym[0] - F, child_idx)
    child_idx = jnp.where(valid | root_slot, child_idx, 0)
    child_pos = jnp.where(valid, cpos, -1)

    ops = node_ops(spec)
    op_of_fun = tuple(ops.index(f.op) for f in spec.functions)
    node_op = jnp.where(node_fun, _lookup(op_of_fun, fsym[:h]), len(ops) - 1).astype(jnp.int32)

    out = dict(symbols=sym.astype(jnp.int32), in_orf=in_orf, orf_len=orf_len, depth=depth.astype(jnp.int32),
               first_child=jnp.where(in_orf & is_fun, first_child, -1).astype(jnp.int32),
               child_pos=child_pos.astype(jnp.int32), child_idx=child_idx.astype(jnp.int32), node_op=node_op)
    # The loop evaluator's tables (LoopKernel): each head node's parent and
    # the parent's argument slot it fills; the terminal of each argument.
    link = (valid & c_fun)[..., None] & (cpos[..., None] == hpos)  # (parent i, slot k, child j)
    has_parent = jnp.any(link, axis=(0, 1))
    parent = jnp.sum(jnp.where(link, hpos[:, None, None], 0), axis=(0, 1))
    pslot = jnp.sum(jnp.where(link, k[None, :, None], 0), axis=(0, 1))
    out["_loop_parent"] = jnp.where(has_parent, parent, -1).astype(jnp.int32)
    out["_loop_slot"] = jnp.where(has_parent, parent * n + pslot, -1).astype(jnp.int32)
    reads_terminal = (valid & ~c_fun) | root_slot
    out["_loop_term_slot"] = jnp.where(reads_terminal, child_idx, -1).astype(jnp.int32)
    out["_loop_link"] = link
    if not neural:
        out.update(child_widx=jnp.full((h, n), -1, jnp.int32), child_w=jnp.zeros((h, n), jnp.float32),
                   theta_idx=jnp.full((h,), -1, jnp.int32), theta=jnp.zeros((h,), jnp.float32),
                   activation=jnp.full((h,), fn.LINEAR, jnp.int32), scaled=jnp.zeros((h,), bool),
                   gain=jnp.ones((h,), jnp.float32), offset=jnp.zeros((h,), jnp.float32))
        return out

    # Weights and thresholds (docs/design.md).  before[j, i]: neuron j
    # takes its Dw entries (and its Dt entry) before neuron i does.
    d = depth[:h]
    if spec.weight_order == "deepest_first":
        # Ferreira's order: deepest level first, left to right in a level.
        before = (d[:, None] > d[None, :]) | ((d[:, None] == d[None, :]) & (hpos[:, None] < hpos[None, :]))
    else:
        before = hpos[:, None] < hpos[None, :]
    before = before & node_fun[:, None]
    w_base = jnp.sum(jnp.where(before, ar[:h, None], 0), axis=0)  # first Dw entry of node i
    t_rank = jnp.sum(before.astype(jnp.int32), axis=0)  # its Dt entry
    slot = jnp.clip(w_base[:, None] + k[None, :], 0, spec.dw_len - 1)
    dw = gene[spec.dw_start : spec.dw_start + spec.dw_len]
    child_widx = jnp.where(valid, _take(dw, slot), -1)
    child_w = jnp.where(valid, _take(warr, jnp.clip(child_widx, 0, spec.array_size - 1)), 0.0)
    if spec.has_dt:
        dt = gene[spec.dt_start : spec.dt_start + spec.dt_len]
        theta_idx = jnp.where(node_fun, _take(dt, jnp.clip(t_rank, 0, h - 1)), -1)
        theta = jnp.where(node_fun, _take(warr, jnp.clip(theta_idx, 0, spec.array_size - 1)), 0.0)
    else:
        theta_idx = jnp.full((h,), -1, jnp.int32)
        theta = jnp.where(node_fun, jnp.float32(spec.fixed_threshold), 0.0)

    fixed = _lookup(tuple(-1 if f.activation is None else ACTIVATION_ID[f.activation] for f in spec.functions),
                    fsym[:h])
    act = jnp.where(fixed < 0, params.activation, fixed)
    act = jnp.where(node_fun, act, fn.LINEAR).astype(jnp.int32)
    scaled = jnp.logical_and(params.scaled, act != fn.LINEAR) & node_fun
    gain, offset = fn.scale_coefficients(act, scaled, params)
    out.update(child_widx=child_widx.astype(jnp.int32), child_w=child_w.astype(jnp.float32),
               theta_idx=theta_idx.astype(jnp.int32), theta=theta.astype(jnp.float32), activation=act,
               scaled=scaled, gain=gain, offset=offset)

    # Dense tables: A (h, T) by terminal, B (h, h) by head node, the child's
    # scaling folded into B and theta.
    onehot_t = (valid & ~c_fun)[..., None] & (child_idx[..., None] == jnp.arange(T))
    onehot_h = (valid & c_fun)[..., None] & (cpos[..., None] == hpos)
    A = jnp.einsum("ik,ikt->it", child_w, onehot_t.astype(jnp.float32))
    # A[0] += the root terminal's one-hot (zeros too: -0.0 + 0.0 is +0.0, as
    # before), as a mask (see child_idx).
    root_row = jnp.where(root_term, (sym[0] - F) == jnp.arange(T), False).astype(jnp.float32)
    A = jnp.where((hpos == 0)[:, None], A + root_row[None, :], A)
    B = jnp.einsum("ik,ikj->ij", child_w, onehot_h.astype(jnp.float32))
    out["_A"] = A
    out["_B"] = B * gain[None, :]
    out["_theta"] = theta - B @ offset
    # The loop evaluator's edge weights: the child's gain folded in as in B.
    out["_loop_edge_w"] = jnp.sum(jnp.where(out["_loop_link"], (child_w[..., None] * gain[None, None, :]), 0.0),
                                  axis=(0, 1))
    return out


def _kernel(spec: GenomeSpec, g: dict, params: fn.EvalParams) -> Kernel:
    G, h, n, T = spec.n_genes, spec.head, spec.max_arity, spec.n_terminals
    lam = jnp.asarray(params.ramp_lambda, jnp.float32)
    eps = jnp.asarray(params.ramp_eps, jnp.float32)
    if not _is_neural_set(spec):
        return Kernel(
            child_idx=tuple(g["child_idx"][a, i, k] for a in range(G) for i in range(h) for k in range(n)),
            node_op=tuple(g["node_op"][a, i] for a in range(G) for i in range(h)),
            ramp_lambda=lam, ramp_eps=eps)
    return Kernel(
        term_w=tuple(g["_A"][a, i, t] for a in range(G) for i in range(h) for t in range(T)),
        head_w=tuple(g["_B"][a, i, j] for a in range(G) for i in range(h) for j in range(i + 1, h)),
        theta=tuple(g["_theta"][a, i] for a in range(G) for i in range(h)),
        activation=tuple(g["activation"][a, i] for a in range(G) for i in range(h)),
        out_gain=tuple(g["gain"][a, 0] for a in range(G)),
        out_offset=tuple(g["offset"][a, 0] for a in range(G)),
        ramp_lambda=lam, ramp_eps=eps)


def _loop_kernel(spec: GenomeSpec, g: dict, params: fn.EvalParams) -> LoopKernel:
    lam = jnp.asarray(params.ramp_lambda, jnp.float32)
    eps = jnp.asarray(params.ramp_eps, jnp.float32)
    head_major = lambda a: jnp.swapaxes(a, 0, 1)  # noqa: E731  (G, h, ...) -> (h, G, ...)
    parent = head_major(g["_loop_parent"])
    if not _is_neural_set(spec):
        return LoopKernel(parent=parent, slot=head_major(g["_loop_slot"]), term_slot=g["_loop_term_slot"],
                          node_op=head_major(g["node_op"]), ramp_lambda=lam, ramp_eps=eps)
    return LoopKernel(parent=parent, edge_w=head_major(g["_loop_edge_w"]), term_w=jnp.moveaxis(g["_A"], 2, 0),
                      theta=g["_theta"], activation=head_major(g["activation"]), out_gain=g["gain"][:, 0],
                      out_offset=g["offset"][:, 0], ramp_lambda=lam, ramp_eps=eps)


def _decode(spec: GenomeSpec, individual: Population, params: fn.EvalParams, loop: bool) -> Program:
    _warn_long_compile(spec)  # at trace time: before anything compiles
    genes = jnp.asarray(individual.genes, jnp.int32)
    weights = jnp.asarray(individual.weights, jnp.float32)
    if weights.shape[-1] == 0:  # non-neural specs carry no weight array
        weights = jnp.zeros(genes.shape[:-1] + (1,), jnp.float32)
    g = jax.vmap(_decode_gene, in_axes=(None, 0, 0, None))(spec, genes, weights, params)
    fields = {f: g[f] for f in Program._fields if f != "kernel"}
    kernel = _loop_kernel(spec, g, params) if loop else _kernel(spec, g, params)
    return Program(**fields, kernel=kernel)


@functools.partial(jax.jit, static_argnums=0)
def decode(spec: GenomeSpec, individual: Population, params: fn.EvalParams) -> Program:
    """Decode ONE individual: ``individual.genes`` (G, L) int32 and
    ``individual.weights`` (G, A) f32 into a :class:`Program` (fixed shapes;
    jit- and vmap-able; ``spec`` static).

    Weights (docs/design.md): the ORF's neurons consume Dw in Ferreira's
    deepest-level-first order (depth descending, then position), each taking
    ``arity`` consecutive Dw entries for its children left to right;
    thresholds come from Dt in the same order, or are all
    ``spec.fixed_threshold`` without Dt.  ``spec.weight_order ==
    "breadth_first"`` consumes both in position order (top-down) instead.
    Jitted with ``spec`` static (inlined when called inside a trace), so an
    eager call compiles once per spec instead of once per primitive.  The
    kernel is a :class:`LoopKernel` when :func:`uses_loop`, else a
    :class:`Kernel`.
    """
    return _decode(spec, individual, params, uses_loop(spec))


def _apply_neural(spec: GenomeSpec, kr: Kernel, x):
    G, h, T = spec.n_genes, spec.head, spec.n_terminals
    cands = activation_candidates(spec)
    tri = [(i, j) for i in range(h) for j in range(i + 1, h)]
    outs = []
    for g in range(G):
        v = [None] * h
        for i in reversed(range(h)):
            base = (g * h + i) * T
            s = kr.term_w[base] * x[0]
            for t in range(1, T):
                s = s + kr.term_w[base + t] * x[t]
            s = s - kr.theta[g * h + i]
            for j in range(i + 1, h):
                s = s + kr.head_w[g * len(tri) + tri.index((i, j))] * v[j]
            a = fn.raw_activation(kr.activation[g * h + i], s, kr.ramp_lambda, kr.ramp_eps, cands)
            v[i] = fn.saturate(a)
        outs.append(fn.saturate(kr.out_gain[g] * v[0] + kr.out_offset[g]))
    return outs


def _apply_ops(spec: GenomeSpec, kr: Kernel, x):
    G, h, n, T = spec.n_genes, spec.head, spec.max_arity, spec.n_terminals
    ops = node_ops(spec)
    # IFLTE only moves inputs around; arithmetic can grow without bound.
    needs_clamp = any(o not in ("iflte", "pass") for o in ops)
    outs = []
    for g in range(G):
        v = [None] * h
        for i in reversed(range(h)):
            args = []
            for k in range(n):
                ci = kr.child_idx[(g * h + i) * n + k]
                c = x[0]
                for t in range(1, T):
                    c = jnp.where(ci == t, x[t], c)
                for j in range(i + 1, h):
                    c = jnp.where(ci == T + j, v[j], c)
                args.append(c)
            out = args[0]  # "pass", the last op
            for o in reversed(range(len(ops) - 1)):
                val = fn.apply_op(ops[o], args[: fn.OP_ARITY[ops[o]]])
                out = jnp.where(kr.node_op[g * h + i] == o, val, out)
            v[i] = fn.saturate(out) if needs_clamp else out
        outs.append(v[0])
    return outs


# The loop evaluator walks the head in blocks of this many positions (neuron
# sets, other sets), last block first, each a ``lax.fori_loop``; a block's
# pushes can only reach positions before its end (a parent precedes its
# child), so each block carries only that prefix of the accumulators: 75 % of
# the element updates of one loop over the whole head at h = 16, 62.5 % at
# h = 32, tending to half for long heads.  Measured
# (``benchmarks/bench_eval.py``, 2000 programs, 2-core CPU, ns per
# evaluation, one loop -> blocks): GEP-NN h = 16: 450-490 -> 370-390, h = 32:
# 1820-2030 -> 1060-1190; moGEP's wider argument carry was slower in blocks
# of 8 (h = 16: 340-490 -> 550-630, 1.3-1.6x) and keeps blocks of 16.
LOOP_BLOCK = (8, 16)


def _head_blocks(h: int, size: int) -> list[tuple[int, int]]:
    """``(start, stop)`` of the evaluator's blocks, last block first."""
    return [(b, min(b + size, h)) for b in reversed(range(0, h, size))]


def _apply_loop(spec: GenomeSpec, kr: LoopKernel, x):
    """Head positions in reverse order in ``lax.fori_loop`` s over blocks of
    positions (module docstring, :data:`LOOP_BLOCK`), each gene with its own
    carry.  Neurons: the carry ``acc`` (stop,) starts at each node's
    terminal terms minus its threshold; node ``i`` reads ``acc[i]`` (its
    children, all at positions ``> i``, have pushed their weighted values
    into it), applies its activation, and pushes ``edge_w * v`` into its
    parent's entry.  Other sets: the carry holds every node's ``n``
    arguments, the terminals' filled in beforehand, and a node writes its
    value into its parent's argument slot.  The push of node ``i`` happens at
    the start of the next iteration, from the carry: pushed in the same
    iteration, XLA fuses the activation into the elements of the update and
    computes it once per element.

    Why a carry per gene: a node's value is then one number per program, a
    contiguous ``(P,)`` vector under ``vmap``, where the activation's
    transcendentals vectorise; one ``(G, stop)`` carry for all genes made it
    a ``(P, G)`` array whose size-``G`` minor axis XLA:CPU loops over.
    Measured (``python -m benchmarks.bench_eval``, 2000 programs, 2-core
    CPU, ns per evaluation, one carry -> a carry per gene, two rounds):
    GEP-NN h = 9: 162-174 -> 127-140, h = 16: 369-388 -> 287-292, h = 32:
    1022-1165 -> 881-899; moGEP h = 9: 434-446 -> 379, h = 32: 1208-1212 ->
    969-986, h = 64: 3817-3952 -> 2622-2781.  The sums are the same, in the
    same order: the outputs are bit-identical."""
    if spec.head >= MINOR_HEAD[0 if _is_neural_set(spec) else 1]:
        return list(_minor_loop(spec)(kr, x))
    return _loop(spec, kr, _loop_init(spec, kr, x), ())


# From these heads on (neuron sets, other sets), ``vmap`` of the loop
# evaluator over programs runs it with the programs on the minor axis
# (:func:`_minor_loop`).  Under a plain ``vmap`` the carry is a ``(P, stop)``
# array: every iteration reads each program's table entries as strided
# elements and updates a short row per program.  With the programs minor
# (carry ``(stop, P)``) both are contiguous vectors, at the price of laying
# the tables out again at every call (``(P, h, G)`` -> ``(h, G, P)``), which
# is why short heads keep the plain vmap.  Measured (the loop in
# ``benchmarks/bench_eval.py``'s setting, 2000 programs, one device, ns per
# evaluation, plain vmap -> programs minor; outputs bit-identical): GEP-NN
# h = 9: 127 -> 140, 12: 184 -> 159, 16: 291 -> 215, 24: 516 -> 281, 32:
# 863 -> 472, 64: 2383 -> 1184; moGEP h = 9: 390 -> 178, 12: 218 -> 227,
# 16: 346 -> 312, 24: 583 -> 434, 32: 1035 -> 598, 64: 2953 -> 1578.
MINOR_HEAD = (12, 9)


@functools.lru_cache(maxsize=None)
def _minor_loop(spec: GenomeSpec):
    """The loop evaluator of ONE program (``_loop`` without batch axes) as a
    ``custom_vmap`` function: under ``vmap`` the batched tables and inputs
    move their batch axis to the end, and the loop runs once over the whole
    batch with ``(stop, P)`` carries (the same operations in the same order:
    the outputs are bit-identical).  Further ``vmap`` levels batch that code
    as usual, their axes in front: the innermost axis (the robots, in the
    simulator) stays the minor one."""

    def plain(kr, x):
        return tuple(_loop(spec, kr, _loop_init(spec, kr, x), ()))

    one = jax.custom_batching.custom_vmap(plain)

    @one.def_vmap
    def _batched(axis_size, in_batched, kr, x):
        kr_batched, x_batched = in_batched
        if not any(jax.tree.leaves(kr_batched)):
            # One program over many inputs: a plain vmap (nothing to turn).
            out = jax.vmap(plain, in_axes=(None, 0))(kr, x)
            return out, tuple(True for _ in out)
        # The carries' start in the batch-major layout (contiguous reads of
        # the terminal tables), then turned; the tables the loop reads are
        # turned themselves.
        init = jax.vmap(lambda k, xi: _loop_init(spec, k, xi), axis_size=axis_size,
                        in_axes=(jax.tree.map(lambda b: 0 if b else None, kr_batched), 0 if x_batched else None))(kr, x)
        init = [jnp.moveaxis(c, 0, -1) for c in init]
        kr = jax.tree.map(lambda a, b: jnp.moveaxis(a, 0, -1) if b else a, kr, kr_batched)
        out = tuple(_loop(spec, kr, init, (axis_size,)))
        return out, tuple(True for _ in out)

    return one


def _loop_init(spec: GenomeSpec, kr: LoopKernel, x) -> list:
    """The loop's carries before the first node, one per gene, for ONE
    program: neurons ``(h,)`` each node's terminal terms minus its
    threshold; other sets ``(h * n,)`` every argument that reads a terminal
    filled in (the others 0)."""
    G, h, T, n = spec.n_genes, spec.head, spec.n_terminals, spec.max_arity
    if _is_neural_set(spec):
        accs = []
        for g in range(G):
            acc = -kr.theta[g]
            for t in range(T):
                acc = acc + kr.term_w[t][g] * x[t]
            accs.append(acc)
        return accs
    argss = []
    for g in range(G):
        args = jnp.zeros((h, n), jnp.float32)
        for t in range(T):
            args = jnp.where(kr.term_slot[g] == t, x[t], args)
        argss.append(args.reshape(h * n))
    return argss


def _loop(spec: GenomeSpec, kr: LoopKernel, init: list, batch: tuple):
    """:func:`_apply_loop` from the carries ``init`` (:func:`_loop_init`)
    for the programs of a trailing ``batch`` shape (``()``: one program):
    each carry is ``(h * width,) + batch``, and every table of ``kr`` the
    loop reads has its one-program shape followed by ``batch``, or only
    the one-program shape (shared by the batch)."""
    G, h, n = spec.n_genes, spec.head, spec.max_arity
    cands = activation_candidates(spec)
    ops = node_ops(spec)
    needs_clamp = any(o not in ("iflte", "pass") for o in ops)
    if _is_neural_set(spec):

        def push(acc, entries, prev, valid, v_prev, g):  # add the weighted value into the parent's entry
            w_prev = jnp.where(valid, kr.edge_w[prev][g], 0.0)
            return acc + jnp.where(entries == kr.parent[prev][g], w_prev * v_prev, 0.0)

        def node(acc, i, g):
            s = jax.lax.dynamic_index_in_dim(acc, i, keepdims=False)
            return fn.saturate(fn.raw_activation(kr.activation[i][g], s, kr.ramp_lambda, kr.ramp_eps, cands))

        v = _push_loop(h, LOOP_BLOCK[0], 1, init, push, node, batch)
        return [fn.saturate(kr.out_gain[g] * v[g] + kr.out_offset[g]) for g in range(G)]

    def push_arg(args, entries, prev, valid, v_prev, g):  # write the value into the parent's argument slot
        slot_prev = jnp.where(valid, kr.slot[prev][g], -1)
        return jnp.where(entries == slot_prev, v_prev, args)

    def node_op(args, i, g):
        a = jax.lax.dynamic_slice_in_dim(args, i * n, n)  # (n,) + batch
        a = [a[k] for k in range(n)]
        v = a[0]  # "pass", the last op
        for o in reversed(range(len(ops) - 1)):
            v = jnp.where(kr.node_op[i][g] == o, fn.apply_op(ops[o], a[: fn.OP_ARITY[ops[o]]]), v)
        return fn.saturate(v) if needs_clamp else v

    return _push_loop(h, LOOP_BLOCK[1], n, init, push_arg, node_op, batch)


def _push_loop(h: int, block: int, width: int, carries: list, push, node, batch: tuple = ()) -> list:
    """The loop of :func:`_apply_loop`: head positions last to first, in
    ``lax.fori_loop`` s over blocks of ``block`` positions, one carry
    ``(h * width,) + batch`` per gene (``width`` entries a position), each
    cut before a block to the prefix its pushes can reach.  An iteration
    first pushes the value of the node evaluated in the one before,
    ``push(carry, entries, prev, valid, v_prev, gene)`` (``valid``: there
    was one), then evaluates node ``i`` from the carry, ``node(carry, i,
    gene)`` -> a value of shape ``batch``.  Returns the roots' values, one a
    gene."""
    genes = range(len(carries))
    v = tuple(jnp.zeros(batch, jnp.float32) for _ in genes)
    carries = tuple(carries)
    for start, stop in _head_blocks(h, block):
        carries = tuple(c[: stop * width] for c in carries)  # positions from stop on are evaluated and pushed
        entries = jnp.arange(stop * width).reshape((-1,) + (1,) * len(batch))

        def body(r, state, stop=stop, entries=entries):
            carries, v_prev = state
            i = stop - 1 - r
            prev = jnp.minimum(i + 1, h - 1)  # the node evaluated last iteration
            carries = tuple(push(carries[g], entries, prev, i + 1 < h, v_prev[g], g) for g in genes)
            return carries, tuple(node(carries[g], i, g) for g in genes)

        carries, v = jax.lax.fori_loop(0, stop - start, body, (carries, v))
    return list(v)


@functools.partial(jax.jit, static_argnums=0)
def apply(spec: GenomeSpec, program: Program, x) -> jax.Array:
    """Evaluate one decoded chromosome on ONE input vector ``x`` (T,) f32;
    returns ``(spec.n_outputs,)`` f32: one value per gene (``multi``: moGEP,
    GEP-NN), the genes folded left to right with ``spec.linker`` (``link``:
    mgGEP), or the single gene (``single``: ugGEP).  A few flops per head
    node and terminal, no gathers; vmap it over robots or samples.  The
    program's kernel picks the evaluator (:class:`Kernel`: the static
    unroll; :class:`LoopKernel`: the loop over head positions).  Jitted with
    ``spec`` static, like :func:`decode`."""
    # Tie the tables to x: nothing derived from the program alone can then be
    # hoisted out of a caller's loop into loop-carried masks (module doc).
    kr, x = jax.lax.optimization_barrier((program.kernel, jnp.asarray(x, jnp.float32)))
    x = fn.saturate(x)
    xs = [x[t] for t in range(spec.n_terminals)]
    if isinstance(kr, LoopKernel):
        roots = _apply_loop(spec, kr, x)
    else:
        roots = _apply_neural(spec, kr, xs) if _is_neural_set(spec) else _apply_ops(spec, kr, xs)
    if spec.combine == "multi":
        return jnp.stack(roots)
    if spec.combine == "single":
        return roots[0][None]
    acc = roots[0]
    for r in roots[1:]:
        acc = fn.link(spec.linker, acc, r)
    return acc[None]


def _evaluate_population(spec: GenomeSpec, pop: Population, params: fn.EvalParams, X):
    # params may be shared (scalar leaves) or per individual (leading P axis).
    p_axis = 0 if jnp.ndim(params.activation) == 1 else None
    progs = jax.vmap(decode, in_axes=(None, 0, p_axis))(spec, pop, params)
    return jax.vmap(lambda prog: jax.vmap(lambda x: apply(spec, prog, x))(X))(progs)


@functools.partial(jax.jit, static_argnums=0)
def evaluate_population(spec: GenomeSpec, pop: Population, params: fn.EvalParams, X) -> jax.Array:
    """Decode a population ``pop`` (genes (P, G, L) int32, weights (P, G, A)
    f32) and evaluate every program on every row of ``X`` (B, T); returns
    (P, B, n_outputs) f32.  Jitted with ``spec`` static: one compilation per
    spec and shapes.  ``params`` is shared (scalar leaves) or per individual
    (leaves with a leading P axis)."""
    return _evaluate_population(spec, pop, params, X)


@functools.partial(jax.jit, static_argnums=0)
def decode_population(spec: GenomeSpec, pop: Population, params: fn.EvalParams) -> Program:
    """:func:`decode` vmapped over a population (params shared)."""
    return jax.vmap(decode, in_axes=(None, 0, None))(spec, pop, params)


def apply_cases(spec: GenomeSpec, programs: Program, X) -> jax.Array:
    """Every program of a batch (leaves with a leading ``P`` axis) on every
    fitness case ``X`` (B, T); returns (P, B, n_outputs) f32.  Pure (not
    jitted): a task's fitness calls it inside the generation's program."""
    return jax.vmap(lambda prog: jax.vmap(lambda x: apply(spec, prog, x))(X))(programs)
