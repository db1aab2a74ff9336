"""Fuzzing the inputs a user writes: config tables, ``--set`` strings, map
texts, simulator parameters and Karva strings never raise anything but the
project's user-error types, and every map the parser accepts gives a finite
fitness in the NumPy reference simulator.

Only validation runs (``load_config``, ``apply_overrides``,
``expand_variants`` and the sweep's pre-compile ``validate``); nothing here
compiles a sweep.  Examples are derandomized (the same ones every run, so a
failure reproduces); ``HYPOTHESIS_PROFILE=explore`` draws fresh, more
numerous ones.
"""

from __future__ import annotations

import ast
import dataclasses
import math
import os
import string
import warnings

import numpy as np
import pytest

hypothesis = pytest.importorskip("hypothesis")
from hypothesis import HealthCheck, event, given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402

from gepjax import karva  # noqa: E402
from gepjax.errors import UserError  # noqa: E402
from gepjax.experiments import config as config_mod  # noqa: E402
from gepjax.experiments import sweep  # noqa: E402
from sims.wallfollow import MapError, SimParamsError, follower, reference, room_from_map, sim_params  # noqa: E402  # noqa: E402

# The user-error types: what a bad input may raise (anything else is a bug).
USER_ERRORS = (UserError, MapError, SimParamsError, karva.GeneError)

settings.register_profile(
    "default",
    max_examples=200,
    deadline=None,
    derandomize=True,
    database=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.filter_too_much],
)
settings.register_profile(
    "explore",
    max_examples=2000,
    deadline=None,
    database=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.filter_too_much],
)
FUZZ = os.environ.get("HYPOTHESIS_PROFILE", "default")


def _fuzz(n: int):
    """The settings of one fuzz test: ``n`` examples (more when exploring)."""
    base = settings.get_profile(FUZZ)
    return settings(base, max_examples=n if FUZZ == "default" else base.max_examples)


# --------------------------------------------------------------------------
# Values a config may hold: numbers near every validator's edges, the
# allowed words of the enum fields, short strings and lists of those.

FIELDS = list(config_mod.field_docs())
WORDS = sorted(
    {
        "ramp",
        "linear",
        "logistic",
        "hyperbolic",
        "step",
        "neural",
        "mixed",
        "iflte",
        "xor",
        "wallfollow",
        "parity3",
        "symreg",
        "multi",
        "link",
        "single",
        "evolved",
        "none",
        "+",
        "-",
        "*",
        "/",
        "2/L",
        "0/L",
        "env1",
        "env2",
        "generated:0",
        "generated:x",
        "F",
        "FL",
        "L",
        "BL",
        "B",
        "BR",
        "R",
        "FR",
        "a",
        "b",
        "rank",
        "clamp_zero",
        "shift_min",
        "swept",
        "cell",
        "simbad",
        "even",
        "every_step",
        "each",
        "all",
        "mean",
        "min",
        "deepest_first",
        "breadth_first",
        "",
        " ",
        "x/L",
    }
)
numbers = st.one_of(
    st.integers(-3, 12),
    st.sampled_from([0, 1, 2, 64, 65, 100, 2**32, -(2**31)]),
    st.floats(-5.0, 5.0, allow_nan=False),
    st.sampled_from([0.0, 0.05, 0.5, 1.0, 1.5, 2.0, 1e-9, math.nan, math.inf, -math.inf]),
)
scalars = st.one_of(numbers, st.booleans(), st.sampled_from(WORDS), st.text(string.printable, max_size=6))
values = st.one_of(scalars, st.lists(scalars, max_size=4), st.lists(st.lists(numbers, max_size=3), max_size=3))
keys = st.one_of(
    st.sampled_from(FIELDS),
    st.sampled_from(["haed", "variants", "label", "seconds", "x.y", ""]),
    st.text(string.ascii_lowercase + "_.", min_size=1, max_size=8),
)

# Small, cheap-to-validate bases: the toy XOR task and a one-room robot.
XOR_BASE = {
    "task": "xor",
    "function_set": "xor",
    "terminals": ["a", "b"],
    "genes": 1,
    "combine": "single",
    "thresholds": 1.0,
    "activation": "step",
    "population": 10,
    "generations": 2,
    "runs": 1,
}
ROBOT_BASE = {"rooms": ["env1"], "population": 10, "generations": 2, "runs": 1, "seconds": 2.0}
# Keep the robot's work small: a huge 'seconds / dt' is a (slow) valid value.
SMALL_WORK = {"seconds", "dt", "noise_trials", "test_starts"}


def _variant_tables():
    table = st.dictionaries(st.sampled_from(FIELDS + ["haed", "label"]), values, max_size=3)
    labelled = st.builds(lambda d, label: {**d, "label": label}, table, st.sampled_from(["a", "b", "", "a b", 3]))
    return st.lists(st.one_of(labelled, table, scalars), max_size=3)


def _choices(name: str) -> list:
    """The allowed words of an enum field, read from its documented kind
    (``'a' | 'b'``)."""
    kind = config_mod.field_docs()[name].rsplit("[", 1)[-1].rstrip("]")
    out = []
    for part in kind.split(" | "):
        try:
            out.append(ast.literal_eval(part.strip()))
        except (ValueError, SyntaxError):
            pass
    return [c for c in out if isinstance(c, str)]


def _near(default, name: str = ""):
    """Values close to a field's default: same type (an enum's own words),
    edge values, and now and then anything."""
    words = _choices(name) if name else []
    if words:
        same = st.sampled_from(words)
    elif isinstance(default, bool):
        same = st.booleans()
    elif isinstance(default, int):
        same = st.one_of(st.integers(-2, 2 * default + 3), st.just(default))
    elif isinstance(default, float):
        same = st.one_of(st.floats(-1.0, 2 * abs(default) + 2.0, allow_nan=False), st.just(default))
    elif isinstance(default, tuple):
        inner = default[0] if default else "a"
        same = st.lists(_near(inner), min_size=0, max_size=len(default) + 1)
    else:
        same = st.sampled_from(WORDS)
    return st.one_of(same, same, same, values)


FIELD_DEFAULTS = {f.name: f.default for f in dataclasses.fields(config_mod.Config) if f.name in config_mod.field_docs()}
near_values = st.sampled_from(sorted(FIELD_DEFAULTS)).flatmap(
    lambda k: st.tuples(st.just(k), _near(FIELD_DEFAULTS[k], k))
)
config_dicts = st.builds(
    lambda base, near, extra, variants: {
        **base,
        **dict(near),
        **extra,
        **({"variants": variants} if variants is not None else {}),
    },
    st.sampled_from([XOR_BASE, ROBOT_BASE, ROBOT_BASE, {}]),
    st.lists(near_values, max_size=3),
    st.one_of(st.just({}), st.just({}), st.dictionaries(keys, values, max_size=2)),
    st.one_of(st.none(), st.none(), _variant_tables(), scalars),
)


def _validate(cfg) -> None:
    """Everything a sweep checks before it compiles."""
    variants = config_mod.expand_variants(cfg)
    if any(
        v.config.task == "wallfollow" and (v.config.seconds / v.config.dt > 2000 or v.config.noise_trials > 8)
        for v in variants
    ):
        return  # valid, but building its arrays is slow: validated elsewhere
    sweep.validate(variants)


@_fuzz(300)
@given(config_dicts)
def test_random_config_tables_raise_only_user_errors(data):
    data = {k: v for k, v in data.items() if not (k in SMALL_WORK and isinstance(v, (int, float)) and v > 100)}
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            _validate(config_mod.load_config(data))
        event("valid")
    except USER_ERRORS as e:
        event(type(e).__name__)
        assert str(e) and "\n" not in str(e) and "<object object" not in str(e), repr(e)


override_values = st.one_of(
    st.sampled_from(
        [
            "5",
            "0",
            "-1",
            "1.5",
            "nan",
            "inf",
            "true",
            "[]",
            "['ramp', 'linear']",
            "[1, 1]",
            "[2, -2]",
            "ramp",
            "'2/L'",
            "none",
            "[[1, 2], [3]]",
            "{a = 1}",
            "=",
            '"',
            "[",
            "'env1'",
            "200",
        ]
    ),
    st.text(string.printable, max_size=10),
)
override_keys = st.one_of(keys, st.sampled_from(["a.head", "b.runs", "a.ramp_eps", "zz.head", "a.", ".head", " "]))


def _literal(v) -> str:
    return sweep._toml_literal(v) if not (isinstance(v, float) and not math.isfinite(v)) else str(v).lower()


near_overrides = near_values.map(
    lambda kv: f"{kv[0]}={_literal(kv[1])}" if not isinstance(kv[1], str) else f"{kv[0]}={kv[1]}"
)
prefixed = st.tuples(st.sampled_from(["a.", "b.", ""]), near_values).map(
    lambda t: f"{t[0]}{t[1][0]}={_literal(t[1][1])}"
)
overrides = st.lists(
    st.one_of(
        near_overrides,
        near_overrides,
        prefixed,
        st.builds(lambda k, v: f"{k}={v}", override_keys, override_values),
        st.text(string.printable, max_size=12),
    ),
    min_size=1,
    max_size=3,
)
BASES = {
    "xor": config_mod.load_config(XOR_BASE),
    "robot": config_mod.load_config(
        {**ROBOT_BASE, "variants": [{"label": "a"}, {"label": "b", "activation": "linear"}]}
    ),
}


@_fuzz(300)
@given(st.sampled_from(sorted(BASES)), overrides)
def test_random_set_strings_raise_only_user_errors(base, items):
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            cfg = config_mod.apply_overrides(BASES[base], items)
            if any(k.split("=", 1)[0].strip().split(".")[-1] in SMALL_WORK for k in items):
                config_mod.expand_variants(cfg)
            else:
                _validate(cfg)
        event("valid")
    except USER_ERRORS as e:
        event(type(e).__name__)
        assert str(e) and "\n" not in str(e) and "<object object" not in str(e), repr(e)


# --------------------------------------------------------------------------
# Maps: mostly well-formed grids (walls round the border, one start), with
# random damage, so that many are accepted and the rest fail in every way.

MAP_CHARS = "#.>^<v"


@st.composite
def map_texts(draw):
    if draw(st.integers(0, 9)) == 0:  # free text
        return draw(st.text(MAP_CHARS + " \n\tx", max_size=40))
    h, w = draw(st.integers(3, 8)), draw(st.integers(3, 9))
    grid = [["#"] * w for _ in range(h)]
    for r in range(1, h - 1):
        for c in range(1, w - 1):
            grid[r][c] = draw(st.sampled_from("..#" if draw(st.booleans()) else "...."))
    if h > 2 and w > 2:
        sr, sc = draw(st.integers(1, h - 2)), draw(st.integers(1, w - 2))
        grid[sr][sc] = draw(st.sampled_from(">^<v"))
    for _ in range(draw(st.integers(0, 2))):  # damage
        r, c = draw(st.integers(0, h - 1)), draw(st.integers(0, w - 1))
        grid[r][c] = draw(st.sampled_from(MAP_CHARS + " x"))
    lines = ["".join(row) for row in grid]
    if draw(st.integers(0, 5)) == 0 and len(lines) > 1:
        lines[-1] = lines[-1][:-1]  # ragged
    return "\n".join(lines) + draw(st.sampled_from(["", "\n", "\n\n", "  \n"]))


FOLLOWER = follower.wall_follower_numpy()


def _constant(readings):
    return 2.0, 2.0


@_fuzz(200)
@given(map_texts())
def test_random_maps_raise_map_errors_or_give_finite_fitness(text):
    try:
        room = room_from_map(text)
    except MapError as e:
        event("MapError")
        assert str(e) and "\n" not in str(e)
        return
    event("accepted")
    assert room.free.any() and room.max_fitness >= 0
    for controller in (FOLLOWER, _constant):
        res = reference.run(room, controller, n_steps=50)
        assert math.isfinite(res.fitness), text
        assert np.isfinite(res.trajectory).all() and res.trajectory.shape == (51, 3)
        # The robot never leaves the room's free cells (walls hold it).
        for x, y, _ in res.trajectory:
            assert reference.in_free_cell(room, x, y), (text, x, y)


sim_fields = st.sampled_from(
    [
        "dt",
        "wheel_distance",
        "collision_penalty",
        "wander_penalty",
        "stationary_penalty",
        "max_wheel_speed",
        "sensor_noise",
        "motor_noise",
        "radius",
        "nope",
        "sensor_period",
    ]
)


@_fuzz(200)
@given(st.dictionaries(sim_fields, st.one_of(numbers, st.text(max_size=3), st.none()), max_size=3))
def test_random_simulator_parameters_raise_only_sim_params_errors(kw):
    try:
        sim_params(**kw)
        event("valid")
    except SimParamsError as e:
        event("SimParamsError")
        assert str(e) and "\n" not in str(e)


# --------------------------------------------------------------------------
# Karva strings: a fixed small spec (one compile per gene layout).

SPEC = config_mod.load_config({**XOR_BASE, "weight_array_size": 10}).spec()


@st.composite
def genes(draw, functions: str, terminals: str, head: int, tail: int, dw: int, dt: int = 0):
    """A gene in Karva notation: head (any symbol), tail (terminals), Dw and
    Dt (digits), then sometimes damaged; now and then free text."""
    if draw(st.integers(0, 5)) == 0:
        return draw(st.text(string.printable, max_size=head + tail + dw + dt + 2))
    part = lambda alphabet, n: draw(st.text(alphabet, min_size=n, max_size=n))  # noqa: E731
    with_dt = dt and draw(st.booleans())
    text = list(
        part(functions + terminals, head)
        + part(terminals, tail)
        + part("0123456789", dw)
        + (part("0123456789", dt) if with_dt else "")
    )
    for _ in range(draw(st.sampled_from([0, 0, 0, 1, 2]))):  # damage: a symbol, a deletion, an insertion
        i = draw(st.integers(0, max(0, len(text) - 1)))
        how = draw(st.sampled_from(["swap", "drop", "add"]))
        c = draw(st.sampled_from(functions + terminals + "0123456789x "))
        if how == "swap" and text:
            text[i] = c
        elif how == "drop" and text:
            del text[i]
        else:
            text.insert(i, c)
    return "".join(text)


@_fuzz(300)
@given(genes("D", "ab", SPEC.head, SPEC.tail, SPEC.dw_len))
def test_random_karva_strings_parse_or_raise_gene_errors(text):
    try:
        row = karva.parse_gene(SPEC, text)
    except USER_ERRORS as e:
        event(type(e).__name__)
        assert str(e) and "\n" not in str(e)
        return
    event("parsed")
    assert row.shape == (SPEC.gene_len,)
    if not any(c.isspace() for c in text):
        assert karva.to_karva(SPEC, row[None])[0] == text


ARITY = {"+": 2, "*": 2, "Q": 1}
INPUTS = {"a": 0.5, "b": -2.0}
NEURAL = {"D": 2, "T": 3}
WEIGHTS = [0.5, -1.0, 1.5, 2.0, -0.25]


@_fuzz(150)
@given(
    st.one_of(
        genes("+*Q", "ab", 3, 4, 0).map(lambda g: (g, False)), genes("DT", "ab", 3, 7, 9, 3).map(lambda g: (g, True))
    )
)
def test_random_karva_strings_evaluate_or_raise_user_errors(case):
    text, neural = case
    try:
        if neural:
            y = karva.evaluate(text, head=3, arity=NEURAL, inputs=INPUTS, weights=WEIGHTS, activation="step")
        else:
            y = karva.evaluate(text, head=3, arity=ARITY, inputs=INPUTS)
    except USER_ERRORS as e:
        event(type(e).__name__)
        assert str(e) and "\n" not in str(e)
        return
    event("evaluated")
    assert isinstance(y, float)
