"""Genetic operators: exact worked examples (Ferreira's Dw transposition
vectors, hand-checked IS/RIS/inversion/recombination cases) and property
tests over thousands of random genomes per example.

Shapes are fixed per spec so every operator compiles once per spec; each
hypothesis example is one call of the compiled, vmapped operator on a batch
of ``N`` genomes."""

import functools

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from gepjax import operators as ops
from gepjax.genome import GenomeSpec, Population, SpecError, function_set, random_population

N = 2048  # genomes per example (even, for pairs)

SPECS = {
    # the paper's GEP-NN: h=4, D/T/Q (n=4), 8 sensors, 2 genes, Dw and Dt: L=37, 74 per chromosome
    "gepnn": GenomeSpec(
        head=4,
        n_genes=2,
        functions=function_set("neural"),
        terminals=("F", "FL", "L", "BL", "B", "BR", "R", "FR"),
        neural=True,
        has_dt=True,
        weight_array_size=100,
    ),
    # plain GEP, 3 genes linked by +, no weight arrays (A = 0)
    "arith": GenomeSpec(
        head=5, n_genes=3, functions=function_set("arithmetic"), terminals=("a", "b", "c"), combine="link", linker="+"
    ),
}

settings.register_profile("ops", max_examples=4, deadline=None, derandomize=True)
SEEDS = st.integers(0, 2**31 - 1)


def _apply_fn(name, spec):
    """Compiled ``(key, pop, rate) -> pop`` for one operator and spec."""
    return jax.jit(functools.partial(ops.apply_operator, name, spec=spec))


@pytest.fixture(scope="module")
def compiled():
    cache = {}

    def get(name, spec_name):
        if (name, spec_name) not in cache:
            cache[(name, spec_name)] = _apply_fn(name, SPECS[spec_name])
        return cache[(name, spec_name)]

    return get


def _pop(seed, spec):
    return random_population(jax.random.key(seed), spec, N)


def _check_valid(spec, before, after):
    assert after.genes.shape == before.genes.shape and after.genes.dtype == jnp.int32
    assert after.weights.shape == before.weights.shape and after.weights.dtype == jnp.float32
    low, high = (np.asarray(x) for x in spec.position_bounds())
    g = np.asarray(after.genes)
    assert (g >= low).all() and (g < high).all(), "a position holds a value outside its domain"
    # tail-only-terminals is part of position_bounds; say it explicitly anyway
    assert (g[..., spec.head : spec.expr_len] >= spec.n_functions).all()
    lo, hi = spec.weight_range
    w = np.asarray(after.weights)
    assert ((w >= lo) & (w <= hi)).all()


@pytest.mark.parametrize("spec_name", sorted(SPECS))
@pytest.mark.parametrize("name", list(ops.OPERATORS))
@settings(settings.get_profile("ops"))
@given(seed=SEEDS)
def test_operator_keeps_shapes_dtypes_and_domains(compiled, name, spec_name, seed):
    spec = SPECS[spec_name]
    fn = compiled(name, spec_name)
    pop = _pop(seed, spec)
    key = jax.random.key(seed + 1)
    out = fn(key, pop, rate=jnp.float32(1.0))
    _check_valid(spec, pop, out)
    same = fn(key, pop, rate=jnp.float32(0.0))
    np.testing.assert_array_equal(same.genes, pop.genes)
    np.testing.assert_array_equal(same.weights, pop.weights)
    _check_specific(name, spec, pop, out)


def _regions(spec, genes):
    g = np.asarray(genes)
    return g[..., : spec.head], g[..., spec.head : spec.expr_len], g[..., spec.expr_len :]


def _check_specific(name, spec, pop, out):
    h0, t0, d0 = _regions(spec, pop.genes)
    h1, t1, d1 = _regions(spec, out.genes)
    w0, w1 = np.asarray(pop.weights), np.asarray(out.weights)
    if name == "point_mutation":
        low, high = (np.asarray(x) for x in spec.position_bounds())
        changeable = (high - low) > 1
        changed = np.asarray(pop.genes) != np.asarray(out.genes)
        # rate 1: every position that has an alternative value changes
        assert (changed == np.broadcast_to(changeable, changed.shape)).all()
        np.testing.assert_array_equal(w0, w1)
    elif name == "weight_mutation":
        np.testing.assert_array_equal(pop.genes, out.genes)
        if w0.size:
            assert (w0 != w1).mean() > 0.99
    elif name == "inversion":
        np.testing.assert_array_equal(t0, t1)
        np.testing.assert_array_equal(d0, d1)
        np.testing.assert_array_equal(np.sort(h0, -1), np.sort(h1, -1))
        np.testing.assert_array_equal(w0, w1)
        assert (h0 != h1).any()
    elif name in ("is_transposition", "ris_transposition"):
        np.testing.assert_array_equal(t0, t1)
        np.testing.assert_array_equal(d0, d1)
        np.testing.assert_array_equal(w0, w1)
        changed = (h0 != h1).any(-1)
        assert changed.any(-1).mean() > 0.5  # per individual: one event each at rate 1
        if name == "is_transposition":
            np.testing.assert_array_equal(h0[..., 0], h1[..., 0])  # never the root
        else:
            assert (h1[..., 0][changed] < spec.n_functions).all()  # RIS roots are functions
            # a gene whose head holds no function is left alone
            no_fun = (h0 >= spec.n_functions).all(-1)
            assert not changed[no_fun].any()
    elif name == "gene_transposition":
        np.testing.assert_array_equal(np.sort(np.asarray(pop.genes), axis=1), np.sort(np.asarray(out.genes), axis=1))
    elif name == "dw_transposition":
        np.testing.assert_array_equal(h0, h1)
        np.testing.assert_array_equal(t0, t1)
        np.testing.assert_array_equal(w0, w1)
        if spec.dw_len:
            s0, s1 = spec.dw_len, spec.dw_len + spec.dt_len
            np.testing.assert_array_equal(np.sort(d0[..., :s0], -1), np.sort(d1[..., :s0], -1))
            np.testing.assert_array_equal(np.sort(d0[..., s0:s1], -1), np.sort(d1[..., s0:s1], -1))
            assert (d0 != d1).any(-1).any(-1).mean() > 0.5
        else:
            np.testing.assert_array_equal(d0, d1)
    elif ops.OPERATORS[name].pair:
        _check_column_pairs(pop, out)


def _check_column_pairs(pop, out):
    """Recombination conserves the multiset of symbols in each position
    column of each pair, and each gene slot's weight array comes from the
    same slot of one of the two parents."""
    for field in ("genes", "weights"):
        a0, b0 = np.asarray(getattr(pop, field))[0::2], np.asarray(getattr(pop, field))[1::2]
        a1, b1 = np.asarray(getattr(out, field))[0::2], np.asarray(getattr(out, field))[1::2]
        np.testing.assert_array_equal(np.minimum(a0, b0), np.minimum(a1, b1))
        np.testing.assert_array_equal(np.maximum(a0, b0), np.maximum(a1, b1))


def _tagged(spec, seed):
    """A random population whose weight arrays are constant tags ``i*G + g``:
    after an operator, a weight array names the individual and gene slot it
    started in."""
    pop = _pop(seed, spec)
    P, G = pop.genes.shape[:2]
    tags = (jnp.arange(P)[:, None] * G + jnp.arange(G)[None, :]).astype(jnp.float32)
    return Population(pop.genes, jnp.broadcast_to(tags[..., None], pop.weights.shape))


@pytest.mark.parametrize("name", ["gene_transposition", "gene_recombination", "one_point", "two_point"])
@settings(settings.get_profile("ops"))
@given(seed=SEEDS)
def test_weight_arrays_travel_with_genes(compiled, name, seed):
    """Gene transposition and gene recombination move a gene's array with
    it; one/two-point recombination moves the arrays of the genes wholly
    on the exchanged side, and a gene cut in the middle keeps its own."""
    spec = SPECS["gepnn"]
    fn = compiled(name, "gepnn")
    pop = _tagged(spec, seed)
    out = fn(jax.random.key(seed), pop, rate=jnp.float32(1.0))
    P, G, _ = pop.genes.shape
    tag = np.asarray(out.weights)[..., 0].astype(int)  # (P, G)
    src_i, src_g = tag // G, tag % G
    genes0, genes1 = np.asarray(pop.genes), np.asarray(out.genes)
    if name == "gene_transposition":
        assert (src_i == np.arange(P)[:, None]).all()
        np.testing.assert_array_equal(genes1, genes0[src_i, src_g])  # the array went where its gene went
        moved = src_g[:, 0]
        expected = np.array([[m] + [g for g in range(G) if g != m] for m in moved])
        np.testing.assert_array_equal(src_g, expected)
    else:
        assert (src_g == np.arange(G)[None, :]).all()  # a slot's array stays in its slot
        partner = np.arange(P) ^ 1
        assert np.isin(src_i, np.stack([np.arange(P), partner], 1)).all()
        from_partner = src_i != np.arange(P)[:, None]
        # a gene that brought its partner's array is wholly the partner's gene
        rows_from_partner = genes1 == genes0[partner]
        assert rows_from_partner.all(-1)[from_partner].all()
        if name == "gene_recombination":
            assert (from_partner.sum(1) == 1).all()
        else:
            # a slot whose genes are (partly) exchanged but whose array stayed
            # is the gene cut in the middle: at most 1 (one-point) or 2 (two-point)
            partly = ((genes1 != genes0).any(-1)) & ~from_partner
            assert partly.sum(1).max() <= (1 if name == "one_point" else 2)


# --- exact worked examples ---------------------------------------------------


def _digits(s):
    return jnp.array([int(c) for c in s], jnp.int32)


def _str(a):
    return "".join(str(int(x)) for x in a)


def test_move_segment_ferreira_vectors():
    dw = _digits("0571745736284668")
    assert _str(ops.move_segment(dw, 11, 5, 4)) == "0571846687457362"
    assert _str(ops.move_segment(dw, 6, 3, 2)) == "0557371746284668"  # a move, not a copy
    assert _str(ops.move_segment(dw, 6, 3, 6)) == "0571745736284668"  # back to its own bond: identity


ARITH1 = GenomeSpec(head=5, n_genes=1, functions=function_set("arithmetic"), terminals=("a", "b", "c"))


def _enc(spec, s):
    return jnp.array([spec.symbols.index(c) for c in s], jnp.int32)


def _dec(spec, a):
    return "".join(spec.symbols[int(i)] for i in a)


def test_is_transposition_example():
    # h=5, n=2 -> tail 6.  Transposon "bca" (positions 5-7, in the tail) inserted at head position 2.
    g = _enc(ARITH1, "*+-/abcabca")[None]
    out = ops.is_transpose_at(g, ARITH1, 0, 5, 3, 0, 2)
    assert _dec(ARITH1, out[0]) == "*+bca" + "bcabca"  # head shifted right and truncated; tail untouched


def test_ris_transposition_example():
    g = _enc(ARITH1, "ab+-*abcabc")[None]
    out = ops.ris_transpose_at(g, ARITH1, 0, 0, 3)  # scan from 0 finds "+" at 2; "+-*" goes to the root
    assert _dec(ARITH1, out[0]) == "+-*ababcabc"
    out = ops.ris_transpose_at(g, ARITH1, 0, 3, 2)  # from 3: "-" then "*a" ... element "-*"
    assert _dec(ARITH1, out[0]) == "-*ab+abcabc"
    out = ops.ris_transpose_at(g, ARITH1, 0, 4, 3)  # "*" at 4, element runs into the tail: "*ab"
    assert _dec(ARITH1, out[0]) == "*abab" + "abcabc"
    none = _enc(ARITH1, "abcababcabc")[None]
    np.testing.assert_array_equal(ops.ris_transpose_at(none, ARITH1, 0, 0, 3), none)


def test_inversion_example():
    g = _enc(ARITH1, "*+-/aabcabc")[None]
    assert _dec(ARITH1, ops.invert_at(g, ARITH1, 0, 1, 3)[0]) == "*/-+aabcabc"


def test_gene_transposition_example():
    genes = jnp.arange(3 * 4).reshape(3, 4)
    weights = jnp.arange(3 * 2, dtype=jnp.float32).reshape(3, 2)
    out = ops.gene_transpose_at(Population(genes, weights), 2)
    np.testing.assert_array_equal(out.genes, genes[jnp.array([2, 0, 1])])
    np.testing.assert_array_equal(out.weights, weights[jnp.array([2, 0, 1])])


def _pair(G=3, L=4, A=2):
    a = Population(jnp.zeros((G, L), jnp.int32), jnp.zeros((G, A)) + jnp.arange(G)[:, None])
    b = Population(jnp.ones((G, L), jnp.int32), jnp.zeros((G, A)) + 10 + jnp.arange(G)[:, None])
    return a, b


def test_one_point_weight_rule():
    a, b = _pair()
    na, nb = ops.one_point_at(a, b, 6)  # cut in the middle of gene 1 (positions 4..7)
    np.testing.assert_array_equal(na.genes.reshape(-1), [0] * 6 + [1] * 6)
    np.testing.assert_array_equal(nb.genes.reshape(-1), [1] * 6 + [0] * 6)
    np.testing.assert_array_equal(na.weights[:, 0], [0, 1, 12])  # gene 1 cut: keeps its own; gene 2 swaps
    np.testing.assert_array_equal(nb.weights[:, 0], [10, 11, 2])
    na, _ = ops.one_point_at(a, b, 4)  # cut on a gene boundary: genes 1 and 2 wholly exchanged
    np.testing.assert_array_equal(na.weights[:, 0], [0, 11, 12])


def test_two_point_weight_rule():
    a, b = _pair()
    na, nb = ops.two_point_at(a, b, 2, 8)  # gene 0 cut, gene 1 wholly inside, gene 2 outside
    np.testing.assert_array_equal(na.genes.reshape(-1), [0, 0, 1, 1, 1, 1, 1, 1, 0, 0, 0, 0])
    np.testing.assert_array_equal(na.weights[:, 0], [0, 11, 2])
    np.testing.assert_array_equal(nb.weights[:, 0], [10, 1, 12])


def test_gene_recombination_example():
    a, b = _pair()
    na, nb = ops.gene_recombine_at(a, b, 1)
    np.testing.assert_array_equal(na.genes[:, 0], [0, 1, 0])
    np.testing.assert_array_equal(na.weights[:, 0], [0, 11, 2])
    np.testing.assert_array_equal(nb.weights[:, 0], [10, 1, 12])


# --- rates ----------------------------------------------------------------------


def test_default_rates():
    r = ops.default_rates(SPECS["gepnn"])
    assert SPECS["gepnn"].chromosome_len == 74
    np.testing.assert_allclose(r.mutation, 2 / 74)
    moGEP = GenomeSpec(head=4, n_genes=2, functions=function_set("iflte"), terminals=tuple("abcdefgh"))
    assert moGEP.chromosome_len == 34
    np.testing.assert_allclose(ops.paper_rates(moGEP).mutation, 2 / 34)
    p = ops.paper_rates(SPECS["gepnn"])
    np.testing.assert_allclose(
        [
            p.one_point,
            p.two_point,
            p.dw_transposition,
            p.is_transposition,
            p.ris_transposition,
            p.gene_transposition,
            p.gene_recombination,
        ],
        [0.7, 0.2, 0.1, 0.1, 0.1, 0.1, 0.1],
    )
    assert float(r.weight_mutation) == pytest.approx(0.01) and float(r.inversion) == 0.0
    assert float(ops.default_rates(SPECS["gepnn"], inversion=0.1).inversion) == pytest.approx(0.1)


@pytest.mark.parametrize("field", ["mutation", "two_point", "dw_transposition"])
@pytest.mark.parametrize("bad", [-0.1, 1.5])
def test_rates_outside_unit_interval_raise_naming_the_field(field, bad):
    with pytest.raises(SpecError, match=field):
        ops.default_rates(SPECS["gepnn"], **{field: bad})


def test_unknown_rate_field_raises():
    with pytest.raises(SpecError, match="mutaton"):
        ops.default_rates(SPECS["gepnn"], mutaton=0.1)
    with pytest.raises(SpecError, match="is_lengths"):
        ops.TransposonLengths(is_lengths=())


# --- vary ----------------------------------------------------------------------------


@pytest.fixture(scope="module")
def vary_fn():
    return jax.jit(ops.vary, static_argnames=("spec", "lengths"))


@settings(settings.get_profile("ops"))
@given(seed=SEEDS)
def test_vary_valid_and_identity_at_zero_rates(vary_fn, seed):
    spec = SPECS["gepnn"]
    pop = _pop(seed, spec)
    key = jax.random.key(seed)
    out = vary_fn(key, pop, spec, ops.paper_rates(spec))
    _check_valid(spec, pop, out)
    changed = (np.asarray(out.genes) != np.asarray(pop.genes)).any((1, 2))
    assert 0.5 < changed.mean() < 1.0  # most individuals vary under Table III rates, not all
    same = vary_fn(key, pop, spec, ops.zero_rates())
    np.testing.assert_array_equal(same.genes, pop.genes)
    np.testing.assert_array_equal(same.weights, pop.weights)


def test_vary_compiles_once_for_any_rates(vary_fn):
    spec = SPECS["gepnn"]
    pop = _pop(0, spec)
    vary_fn(jax.random.key(0), pop, spec, ops.paper_rates(spec))
    n = vary_fn._cache_size()
    vary_fn(jax.random.key(1), pop, spec, ops.default_rates(spec, mutation=0.3, inversion=0.2))
    assert vary_fn._cache_size() == n


def test_vary_odd_population():
    spec = SPECS["arith"]
    pop = random_population(jax.random.key(3), spec, 7)
    out = jax.jit(ops.vary, static_argnames=("spec", "lengths"))(jax.random.key(0), pop, spec, ops.default_rates(spec))
    _check_valid(spec, pop, out)
