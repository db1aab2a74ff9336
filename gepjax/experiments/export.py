"""Evolved controllers as files: a JSON document, a standalone NumPy module
and a dependency-free C99 function, all evaluating the same network.

``gepjax export RESULTS_DIR [--variant LABEL] [--room NAME] [--run K]
[--format json|python|c] [-o FILE]`` writes the best chromosome of one run
of a results folder (default: the run with the highest best fitness over
its room's maximum, ties to the first in (variant, room, run) order).

The JSON document (``format = "gepjax-controller"``, ``format_version =
1``) holds:

- ``genome``: the layout (head, tail, genes, function set with arities and
  ops, terminals in order, Dw/Dt, weight order, fixed threshold);
- ``evaluation``: activation, scaling (equation 9) on or off, its target
  range, the ramp's ``lambda`` and ``eps`` (equation 5), the saturation
  bound and the protected-division guard;
- ``genes``: per gene (one per output) its Karva string, its readable
  expression, the raw integer gene and weight array, and the decoded network:
  the ORF's function nodes by Karva position, each with its op, activation,
  resolved input weights (Dw), threshold (Dt), and the scaling gain and
  offset of equation (9) as ``gain * f + offset``;
- ``inputs``/``outputs``: what the controller reads and returns (the robot:
  readings F, FL, L, BL, B, BR, R, FR in metres, wheel speeds in m/s);
- ``simulator``: every field the problem declares (the robot's dt, radius,
  wheel distance, sensor angles and range, refresh, noise, max wheel speed,
  collision rule, penalties);
- ``provenance``: config name, variant, room, run, seed, fitness, the first
  generation whose best equals the run's best, package version;
- ``test_vectors``: 16 inputs with the engine's outputs, checked by every
  loader (:func:`load_controller`, the Python module at import, the C
  file's ``*_self_test``).

A network evaluates as the engine does (``gepjax.activations``): inputs and
node values clamped to ``[-SATURATION, SATURATION]``; a neuron (equation 2)
is ``v = gain * f(sum_k w_k v_k - theta) + offset`` with ``f`` one of
equations (4)-(7) or the step; IFLTE is ``c if a <= b else d``; ``/`` is
protected (1 when ``|b| < 1e-6``) and ``Q`` is ``sqrt(|x|)``.  Everything is
float32.

Examples:
    >>> import numpy as np
    >>> doc = example_document()
    >>> ctrl = Controller(doc)
    >>> [round(float(v), 3) for v in ctrl(np.full(8, 0.5))]
    [0.5, -0.7]
"""

from __future__ import annotations

import json
import math
import pathlib
from typing import Any, Sequence

import numpy as np

from gepjax.errors import UserError

FORMAT = "gepjax-controller"
FORMAT_VERSION = 1
FORMATS = ("json", "python", "c")
SUFFIX = {"json": ".json", "python": ".py", "c": ".c"}
N_TEST_VECTORS = 16
# Test vectors agree when |a - b| <= RTOL * max(1, |b|) (float32 arithmetic in
# another order); they are chosen at least MARGIN away from every
# discontinuity (ramp +-eps, step threshold, IFLTE tie, division guard).
RTOL = 1e-5
MARGIN = 1e-3

SATURATION = 2.0**100  # gepjax.activations.SATURATION, repeated so loaders need nothing else
PROTECTED_DIV_EPS = 1e-6
ACTIVATIONS = ("linear", "ramp", "logistic", "hyperbolic", "step")
OPS = ("add", "sub", "mul", "div", "sqrt", "iflte", "neuron")


# --- the NumPy evaluator (load_controller; test-vector selection) ----------


def _activation_np(name: str, x, lam, eps, one):
    if name == "linear":
        return x
    if name == "ramp":
        return np.where(x >= eps, lam, np.where(x <= -eps, -lam, x))
    if name in ("logistic", "hyperbolic"):
        with np.errstate(over="ignore"):
            sig = one / (one + np.exp(-x))
        return sig if name == "logistic" else (one + one) * sig - one
    if name == "step":
        return np.where(x >= 0, one, one - one)
    raise UserError("activation", f"must be one of {ACTIVATIONS}, got {name!r}")


def run_network(doc: dict, x, dtype=np.float32, margins: bool = False):
    """Evaluate a controller document's networks on inputs ``x`` ((T,) or
    (N, T), in ``doc["inputs"]`` order) in ``dtype`` arithmetic.

    Args:
        doc: a controller document (:func:`controller_document`).
        x: the inputs.
        dtype: ``np.float32`` (the engine's arithmetic) or ``np.float64``.
        margins: also return, per input vector, the smallest distance of a
            node's pre-activation from a discontinuity (the ramp's
            ``+-eps``, a step threshold, an IFLTE tie between unequal values,
            the division guard; ``inf`` when there is none).

    Returns:
        ``(N, n_outputs)`` (or ``(n_outputs,)``) outputs, and with
        ``margins`` the ``(N,)`` (or scalar) margins.
    """
    ev = doc["evaluation"]
    f = np.dtype(dtype).type
    one, S = f(1.0), f(SATURATION)
    lam, eps = f(ev["ramp_lambda"]), f(ev["ramp_eps"])
    div_eps = f(np.float32(PROTECTED_DIV_EPS))
    arr = np.asarray(x, dtype)
    single = arr.ndim == 1
    arr = np.atleast_2d(arr)
    if arr.shape[-1] != len(doc["inputs"]):
        raise UserError("readings", f"expected {len(doc['inputs'])} values ({', '.join(doc['inputs'])}) per vector, "
                        f"got shape {np.shape(x)}")
    arr = np.clip(arr, -S, S)
    col = {name: i for i, name in enumerate(doc["inputs"])}
    margin = np.full(arr.shape[0], np.inf)
    outs = []
    for gene in doc["genes"]:
        vals: dict[int, np.ndarray] = {}

        def ref(r):
            return arr[:, col[r["terminal"]]] if "terminal" in r else vals[r["node"]]

        for node in sorted(gene["nodes"], key=lambda n: -n["position"]):
            args = [ref(r) for r in node["inputs"]]
            op = node["op"]
            if op == "neuron":
                s = f(node["inputs"][0]["weight"]) * args[0]
                for r, a in zip(node["inputs"][1:], args[1:]):
                    s = s + f(r["weight"]) * a
                s = s - f(node["threshold"])
                act = node["activation"]
                if margins and act == "ramp":
                    margin = np.minimum(margin, np.minimum(np.abs(s - eps), np.abs(s + eps)))
                if margins and act == "step":
                    margin = np.minimum(margin, np.abs(s))
                v = np.clip(_activation_np(act, s, lam, eps, one), -S, S)
                if node["scaled"]:
                    v = np.clip(f(node["gain"]) * v + f(node["offset"]), -S, S)
            elif op == "iflte":
                a, b, c, d = args
                if margins:
                    margin = np.minimum(margin, np.where(a != b, np.abs(a - b), np.inf))
                v = np.where(a <= b, c, d)
            elif op == "div":
                a, b = args
                small = np.abs(b) < div_eps
                if margins:
                    margin = np.minimum(margin, np.abs(np.abs(b) - div_eps))
                v = np.clip(np.where(small, one, a / np.where(small, one, b)), -S, S)
            elif op == "sqrt":
                v = np.sqrt(np.abs(args[0]))
            elif op in ("add", "sub", "mul"):
                a, b = args
                v = np.clip(a + b if op == "add" else a - b if op == "sub" else a * b, -S, S)
            else:
                raise UserError("op", f"node op must be one of {OPS}, got {op!r}")
            vals[node["position"]] = np.asarray(v, dtype)
        outs.append(ref(gene["root"]))
    out = np.stack(outs, axis=-1).astype(dtype)
    out = out[0] if single else out
    if margins:
        return out, (margin[0] if single else margin)
    return out


class Controller:
    """An exported controller: a NumPy callable and its document.

    ``controller(readings)`` maps ``(T,)`` inputs to ``(n_outputs,)``
    outputs, or ``(N, T)`` to ``(N, n_outputs)``, float32 (the robot: the 8
    readings F, FL, L, BL, B, BR, R, FR in metres to ``(v_left, v_right)``
    in m/s, before the ``max_wheel_speed`` clip, which the caller applies).

    Args:
        document: a controller document (a dict as :func:`controller_document`
            builds it or a JSON file holds).
        source: where it came from, for error messages.

    Raises:
        UserError: another format or version, missing keys, or test vectors
            the network does not reproduce.

    Examples:
        >>> ctrl = Controller(example_document())
        >>> ctrl.inputs[:3], ctrl.outputs
        (['F', 'FL', 'L'], ['v_left', 'v_right'])
    """

    def __init__(self, document: dict, source: str = "controller"):
        self.source = str(source)
        check_document(document, self.source)
        self.document = document
        check_test_vectors(document, self.source)

    # --- the callable -------------------------------------------------------
    def __call__(self, readings) -> np.ndarray:
        return run_network(self.document, readings, np.float32)

    # --- fields ---------------------------------------------------------------
    @property
    def inputs(self) -> list[str]:
        return list(self.document["inputs"])

    @property
    def outputs(self) -> list[str]:
        return list(self.document["outputs"])

    @property
    def task(self) -> str:
        return self.document["task"]

    @property
    def simulator(self) -> dict:
        return dict(self.document.get("simulator", {}))

    @property
    def provenance(self) -> dict:
        return dict(self.document.get("provenance", {}))

    @property
    def label(self) -> str:
        """``variant/room/run K`` (from the provenance)."""
        p = self.document.get("provenance", {})
        return f"{p.get('variant', '?')}/{p.get('room', '?')}/run {p.get('run', '?')}"

    @property
    def slug(self) -> str:
        """A file-name-safe ``<variant>_<room>_run<K>``."""
        from gepjax.experiments.names import safe_name

        p = self.document.get("provenance", {})
        return safe_name(f"{p.get('variant', 'controller')}_{safe_name(str(p.get('room', '')))}_run{p.get('run', '')}")

    @property
    def train_rooms(self) -> list[str]:
        p = self.document.get("provenance", {})
        return list(p.get("train_rooms") or ([p["room"]] if "room" in p else []))

    def spec(self):
        """The :class:`~gepjax.genome.GenomeSpec` of the genome layout."""
        return spec_of(self.document["genome"])

    def individual(self):
        """The chromosome as a :class:`~gepjax.genome.Population` of one
        (genes ``(G, L)`` int32, weights ``(G, A)`` float32)."""
        from gepjax.genome import Population

        genes = np.array([g["raw"]["gene"] for g in self.document["genes"]], np.int32)
        weights = np.array([g["raw"]["weights"] for g in self.document["genes"]], np.float32)
        return Population(genes, weights.reshape(len(genes), -1))

    def eval_params(self):
        """The traced :class:`~gepjax.activations.EvalParams`."""
        from gepjax.activations import eval_params

        ev = self.document["evaluation"]
        return eval_params(ev["activation"], ev["scaled"], ev["ramp_lambda"], ev["ramp_eps"],
                           tuple(ev["scale_range"]), spec=self.spec())

    def save(self, path, format: str = "json") -> list[pathlib.Path]:
        """Write the controller as ``format`` (:func:`write`)."""
        return write(self.document, path, format)

    def __repr__(self):
        return f"Controller({self.label}, task={self.task!r}, genes={len(self.document['genes'])})"


def spec_of(genome: dict):
    """The :class:`~gepjax.genome.GenomeSpec` of a document's ``genome``."""
    from gepjax.genome import Function, GenomeSpec

    return GenomeSpec(
        head=int(genome["head"]), n_genes=int(genome["n_genes"]),
        functions=tuple(Function(f["name"], int(f["arity"]), f["op"], f.get("activation")) for f in genome["functions"]),
        terminals=tuple(genome["terminals"]), neural=bool(genome["neural"]), has_dt=bool(genome["has_dt"]),
        weight_array_size=int(genome["weight_array_size"]), weight_range=tuple(genome["weight_range"]),
        combine=genome["combine"], linker=genome.get("linker"), weight_order=genome["weight_order"],
        fixed_threshold=float(genome["fixed_threshold"]),
    )


_REQUIRED = ("task", "inputs", "outputs", "genome", "evaluation", "genes", "test_vectors")


def check_document(doc, source: str = "controller") -> None:
    """Raise a one-line :class:`UserError` unless ``doc`` is a controller
    document of this format and version with every required key."""
    if not isinstance(doc, dict) or doc.get("format") != FORMAT:
        got = doc.get("format") if isinstance(doc, dict) else type(doc).__name__
        raise UserError(source, f"not a gepjax controller (format must be {FORMAT!r}, got {got!r})")
    version = doc.get("format_version")
    if version != FORMAT_VERSION:
        raise UserError(source, f"format_version {version!r} is not supported; this gepjax reads version {FORMAT_VERSION}")
    missing = [k for k in _REQUIRED if k not in doc]
    if missing:
        raise UserError(source, f"missing key(s) {missing}")
    for gene in doc["genes"]:
        for node in gene["nodes"]:
            if node["op"] not in OPS:
                raise UserError(source, f"node op must be one of {OPS}, got {node['op']!r}")
            if node["op"] == "neuron" and node["activation"] not in ACTIVATIONS:
                raise UserError(source, f"activation must be one of {ACTIVATIONS}, got {node['activation']!r}")


def _close(a, b) -> np.ndarray:
    a, b = np.asarray(a, np.float64), np.asarray(b, np.float64)
    return (np.abs(a - b) <= RTOL * np.maximum(1.0, np.abs(b))) | (np.isnan(a) & np.isnan(b))


def check_test_vectors(doc: dict, source: str = "controller") -> None:
    """Evaluate the document's test vectors; raise a one-line
    :class:`UserError` naming the first that disagrees."""
    tv = doc["test_vectors"]
    x = np.asarray(tv["inputs"], np.float32)
    want = np.asarray(tv["outputs"], np.float64)
    got = run_network(doc, x, np.float32)
    ok = _close(got, want)
    if not ok.all():
        i = int(np.argwhere(~ok.all(axis=-1))[0, 0])
        raise UserError(source, f"test vector {i}: the network gives {got[i].tolist()}, the file records "
                        f"{want[i].tolist()} (tolerance {RTOL:g} relative): the file is damaged or was edited")


def load_controller(path) -> Controller:
    """Read a controller JSON file (``gepjax export``) into a NumPy callable.

    Args:
        path: the ``.json`` file.

    Returns:
        A :class:`Controller`: ``controller(readings)`` ``(8,) -> (2,)`` or
        ``(N, 8) -> (N, 2)`` wheel speeds for the robot.

    Raises:
        UserError: unreadable file, another format or version, or test
            vectors the network does not reproduce (one line, naming the file).

    Examples:
        >>> import tempfile, numpy as np
        >>> path = pathlib.Path(tempfile.mkdtemp()) / "c.json"
        >>> _ = write(example_document(), path)
        >>> load_controller(path)(np.zeros((3, 8))).shape
        (3, 2)
    """
    p = pathlib.Path(path)
    try:
        doc = json.loads(p.read_text(encoding="utf-8"))
    except OSError as e:
        raise UserError(str(p), f"cannot read the controller file ({e.strerror or e})") from None
    except UnicodeDecodeError as e:
        raise UserError(str(p), f"not a controller file: not UTF-8 text (byte {e.start})") from None
    except json.JSONDecodeError as e:
        raise UserError(str(p), f"not JSON (line {e.lineno}, column {e.colno}: {e.msg})") from None
    return Controller(doc, source=str(p))


# --- building a document ----------------------------------------------------


def _genome_dict(spec) -> dict:
    return {
        "head": spec.head, "tail": spec.tail, "n_genes": spec.n_genes, "gene_len": spec.gene_len,
        "layout": {"head": [0, spec.head], "tail": [spec.head, spec.expr_len],
                   "dw": [spec.dw_start, spec.dw_start + spec.dw_len],
                   "dt": [spec.dt_start, spec.dt_start + spec.dt_len]},
        "functions": [{"name": f.name, "arity": f.arity, "op": f.op, "activation": f.activation} for f in spec.functions],
        "terminals": list(spec.terminals), "neural": spec.neural, "has_dt": spec.has_dt,
        "weight_array_size": spec.weight_array_size, "weight_range": [float(v) for v in spec.weight_range],
        "combine": spec.combine, "linker": spec.linker, "weight_order": spec.weight_order,
        "fixed_threshold": float(spec.fixed_threshold),
        "symbols": "0..F-1 are the functions in order, F..F+T-1 the terminals in order; Dw/Dt hold weight-array indices",
    }


def networks(spec, individual, params) -> list[dict]:
    """The decoded network of each gene of one individual, as the engine
    decodes it (``gepjax.program.decode``): its function nodes by Karva
    position with resolved weights, thresholds, activations and equation
    (9)'s gain and offset, and the root (``{"node": 0}``, or
    ``{"terminal": name}`` for a one-terminal gene)."""
    import jax

    from gepjax.activations import ACTIVATIONS as ACTS
    from gepjax.genome import Population
    from gepjax.program import decode

    ind = Population(np.asarray(individual.genes, np.int32), np.asarray(individual.weights, np.float32))
    prog = jax.tree_util.tree_map(np.asarray, decode(spec, ind, params))
    F, h = spec.n_functions, spec.head
    out = []
    for g in range(spec.n_genes):
        sym = prog.symbols[g]

        def ref(p):
            s = int(sym[p])
            return {"terminal": spec.terminals[s - F]} if (s >= F or p >= h) else {"node": int(p)}

        nodes = []
        for p in range(h):
            if not (prog.in_orf[g, p] and int(sym[p]) < F):
                continue
            fun = spec.functions[int(sym[p])]
            kids = [int(prog.child_pos[g, p, k]) for k in range(fun.arity)]
            node = {"position": p, "symbol": fun.name, "op": fun.op, "inputs": [ref(c) for c in kids]}
            if fun.op == "neuron":
                for k, r in enumerate(node["inputs"]):
                    r["weight"] = float(prog.child_w[g, p, k])
                    r["weight_index"] = int(prog.child_widx[g, p, k])
                node.update(activation=ACTS[int(prog.activation[g, p])], threshold=float(prog.theta[g, p]),
                            threshold_index=int(prog.theta_idx[g, p]), scaled=bool(prog.scaled[g, p]),
                            gain=float(prog.gain[g, p]), offset=float(prog.offset[g, p]))
            nodes.append(node)
        out.append({"root": ref(0), "nodes": nodes})
    return out


def _candidates(n_inputs: int, low: float, high: float, n: int = 256) -> np.ndarray:
    rng = np.random.default_rng(20240229)
    x = rng.uniform(low, high, (n, n_inputs)).astype(np.float32)
    x[0], x[1] = low, high
    x[2] = np.where(np.arange(n_inputs) % 2 == 0, low, high)
    return x


def controller_document(spec, individual, params, *, task: str, inputs: Sequence[str], outputs: Sequence[str],
                        input_range=(0.0, 1.5), simulator: dict | None = None, provenance: dict | None = None,
                        eval_fields: dict | None = None, expression: Sequence[str] | None = None) -> dict:
    """The JSON document of one evolved chromosome.

    Args:
        spec: its :class:`~gepjax.genome.GenomeSpec` (``combine = "multi"``:
            one output per gene).
        individual: genes ``(G, L)`` and weights ``(G, A)``.
        params: the :class:`~gepjax.activations.EvalParams` it evolved with.
        task: the registered problem.
        inputs: names of the controller's input vector, in order (every
            terminal must be among them).
        outputs: one name per gene.
        input_range: ``(low, high)`` of the inputs, for the test vectors.
        simulator: the problem's simulator fields.
        provenance: where the chromosome came from.
        eval_fields: activation, scaled, ramp_lambda, ramp_eps, scale_range.
        expression: the genes as readable text (default
            :func:`gepjax.karva.to_expression`).

    Returns:
        The document (a JSON-able dict).
    """
    from gepjax import karva
    from gepjax.genome import Population
    from gepjax.program import evaluate_population

    if spec.combine != "multi":
        raise UserError("combine", f"only controllers with one output per gene (combine = 'multi') can be exported, got {spec.combine!r}")
    if len(outputs) != spec.n_genes:
        raise UserError("genes", f"the problem has {len(outputs)} outputs ({', '.join(outputs)}), the genome {spec.n_genes} genes")
    missing = [t for t in spec.terminals if t not in inputs]
    if missing:
        raise UserError("terminals", f"{missing} are not inputs of the problem ({', '.join(inputs)})")
    genes = np.asarray(individual.genes, np.int32)
    weights = np.asarray(individual.weights, np.float32)
    ind = Population(genes, weights)
    ev = dict(eval_fields or {})
    evaluation = {
        "activation": ev.get("activation", "linear"), "scaled": bool(ev.get("scaled", False)),
        "scale_range": [float(v) for v in ev.get("scale_range", (-2.0, 2.0))],
        "ramp_lambda": float(ev.get("ramp_lambda", 2.0)), "ramp_eps": float(ev.get("ramp_eps", 1.5)),
        "saturation": SATURATION, "protected_div_eps": PROTECTED_DIV_EPS,
        "dtype": "float32",
        "neuron": "v = gain * f(sum_k w_k v_k - theta) + offset, f of equations (4)-(7) or the step; "
                  "gain 1 and offset 0 unless scaled (equation 9)",
    }
    karvas = karva.to_karva(spec, ind)
    exprs = list(expression) if expression is not None else karva.to_expression(spec, ind, params)
    nets = networks(spec, ind, params)
    doc: dict[str, Any] = {
        "format": FORMAT, "format_version": FORMAT_VERSION, "task": task,
        "inputs": list(inputs), "input_range": [float(input_range[0]), float(input_range[1])],
        "outputs": list(outputs), "genome": _genome_dict(spec), "evaluation": evaluation,
        "genes": [
            {"output": outputs[g], "karva": karvas[g], "expression": exprs[g],
             "raw": {"gene": genes[g].tolist(), "weights": [float(w) for w in weights[g]]}, **nets[g]}
            for g in range(spec.n_genes)
        ],
        "simulator": dict(simulator or {}),
        "provenance": dict(provenance or {}),
    }
    # Test vectors: candidates in the input range (the edges first), the
    # engine's outputs, keeping 16 that stay clear of every discontinuity.
    cand = _candidates(len(inputs), *input_range)
    cols = [list(inputs).index(t) for t in spec.terminals]
    engine = np.asarray(evaluate_population(spec, Population(genes[None], weights[None]), params, cand[:, cols]))[0]
    _, margin = run_network({**doc, "test_vectors": None}, cand, np.float64, margins=True)
    order = [i for i in range(len(cand)) if margin[i] > MARGIN]
    order += sorted(set(range(len(cand))) - set(order), key=lambda i: -margin[i])
    keep = sorted(order[:N_TEST_VECTORS])
    doc["test_vectors"] = {
        "inputs": cand[keep].astype(np.float64).tolist(), "outputs": engine[keep].astype(np.float64).tolist(),
        "tolerance": f"|a - b| <= {RTOL:g} * max(1, |b|)",
    }
    check_test_vectors(doc, "export")
    return doc


def example_document() -> dict:
    """A small hand-made robot controller document, for examples and tests:
    one ramp neuron per wheel (equation 5), left ``ramp(1.0*F + 0.0*R)``,
    right ``ramp(1.0*R + 0.0*L - 1.2)``."""
    from gepjax.activations import eval_params
    from gepjax.genome import GenomeSpec, Population, function_set

    sensors = ("F", "FL", "L", "BL", "B", "BR", "R", "FR")
    spec = GenomeSpec(head=1, n_genes=2, functions=function_set("xor"), terminals=sensors, neural=True, has_dt=True,
                      weight_array_size=3)
    t = {name: 1 + i for i, name in enumerate(sensors)}  # terminal symbols follow the one function
    genes = np.array([[0, t["F"], t["R"], 0, 1, 2], [0, t["R"], t["L"], 0, 1, 2]], np.int32)
    weights = np.array([[1.0, 0.0, 0.0], [1.0, 0.0, 1.2]], np.float32)
    return controller_document(spec, Population(genes, weights), eval_params("ramp", spec=spec), task="wallfollow",
                               inputs=sensors, outputs=("v_left", "v_right"), input_range=(0.0, 1.5),
                               provenance={"variant": "example", "room": "env1", "train_rooms": ["env1"], "run": 0},
                               eval_fields={"activation": "ramp"})


# --- results folders ----------------------------------------------------------


def _run_best(best_fitness: np.ndarray) -> np.ndarray:
    return np.max(np.where(np.isnan(best_fitness), -np.inf, best_fitness), axis=-1)


class ResultsFolder:
    """A results folder's configs, best chromosomes and histories, read once
    (the source of :func:`export_document` and of ``gepjax evaluate``)."""

    def __init__(self, directory):
        from gepjax.experiments.config import ConfigError, expand_variants, load_config
        from gepjax.experiments.results import SweepResult

        d = pathlib.Path(directory)
        if not d.is_dir():
            raise UserError(str(d), "is not a results folder (no such directory)")
        for name in ("config.toml", "summary.json", "history.csv"):
            if not (d / name).is_file():
                raise UserError(str(d / name), "missing: not a complete results folder (a sweep writes config.toml, "
                                "summary.json, history.csv and best_<variant>.npz)")
        self.dir = d
        try:
            self.config = load_config(d / "config.toml")
        except ConfigError as e:
            raise UserError(str(d / "config.toml"), str(e)) from None
        self.result = SweepResult.load(d)
        self.variants = {v.label: v.config for v in expand_variants(self.config)}
        self.problem = self.config.problem
        if self.problem.hook("export") is None:
            raise UserError("task", f"task {self.problem.name!r} has no export hook: only controllers of a problem "
                            "that declares one (wallfollow) can be exported or evaluated")

    def arrays(self, variant: str) -> dict:
        from gepjax.experiments.names import safe_name

        f = self.dir / f"best_{safe_name(variant)}.npz"
        if not f.is_file():
            raise UserError(str(f), f"missing: the results folder holds no best chromosomes of variant {variant!r}")
        with np.load(f) as z:
            return {"genes": np.asarray(z["genes"]), "weights": np.asarray(z["weights"])}

    def select(self, variant: str | None = None, room: str | None = None, run: int | None = None) -> tuple[int, int, int]:
        """``(variant, room, run)`` indices: the given ones, the others chosen
        by the highest best fitness over the room's maximum (ties: the first
        in (variant, room, run) order)."""
        res = self.result
        vs = list(range(len(res.variants)))
        rs = list(range(len(res.rooms)))
        ks = list(range(res.n_runs))
        if variant is not None:
            if variant not in res.variants:
                raise UserError("variant", f"{variant!r} is not in {self.dir}; variants: {', '.join(res.variants)}")
            vs = [res.variants.index(variant)]
        if room is not None:
            if room not in res.rooms:
                raise UserError("room", f"{room!r} is not a room of {self.dir}; rooms: {', '.join(res.rooms)}")
            rs = [res.rooms.index(room)]
        if run is not None:
            if not 0 <= int(run) < res.n_runs:
                raise UserError("run", f"must be in 0..{res.n_runs - 1}, got {run}")
            ks = [int(run)]
        best = _run_best(res.best_fitness)
        score = best / np.where(res.max_fitness == 0, 1.0, np.abs(res.max_fitness))[None, :, None]
        top = None
        for v in vs:
            for r in rs:
                for k in ks:
                    if top is None or score[v, r, k] > score[top]:
                        top = (v, r, k)
        return top

    def document(self, v: int, r: int, k: int, arrays: dict | None = None) -> dict:
        """The controller document of run ``k`` of variant ``v`` in room ``r``."""
        import gepjax
        from gepjax.experiments.build import eval_params_of
        from gepjax.genome import Population

        res = self.result
        label, room = res.variants[v], res.rooms[r]
        if label not in self.variants:
            raise UserError("variant", f"{label!r} of summary.json is not a variant of config.toml")
        cfg = self.variants[label]
        arrs = arrays if arrays is not None else self.arrays(label)
        hist = res.best_fitness[v, r, k]
        best = float(_run_best(hist[None])[0])
        first = int(np.argmax(hist >= best)) if math.isfinite(best) else -1
        seed = cfg.seed
        fields = self.problem.hook("export")(cfg, room)
        prov = {
            "config": self.config.name, "variant": label, "room": room,
            "train_rooms": list(fields.get("train_rooms", [room])), "run": k,
            "seed": seed, "run_stream": f"run {k} uses the stream of (seed {seed}, run {k})",
            "fitness": best, "max_fitness": float(res.max_fitness[r]),
            "first_best_generation": first, "generations": res.n_generations,
            "gepjax_version": gepjax.__version__, "results_dir": self.dir.name,
        }
        ind = Population(arrs["genes"][r, k], arrs["weights"][r, k])
        return controller_document(
            cfg.spec(), ind, eval_params_of(cfg), task=self.problem.name, inputs=fields["inputs"],
            outputs=fields["outputs"], input_range=fields.get("input_range", (0.0, 1.0)),
            simulator=fields.get("simulator"), provenance=prov, eval_fields=cfg.eval_kwargs() if cfg.neural else None,
        )


def export_document(results_dir, variant: str | None = None, room: str | None = None, run: int | None = None) -> dict:
    """The controller document of one run of a results folder.

    Args:
        results_dir: a folder written by ``gepjax sweep``.
        variant, room, run: pick the run; unset ones are chosen by the
            highest best fitness over the room's maximum, ties to the first
            in (variant, room, run) order.

    Raises:
        UserError: not a results folder, a problem without an export hook,
            an unknown variant, room or run, a missing ``best_<variant>.npz``.
    """
    folder = ResultsFolder(results_dir)
    return folder.document(*folder.select(variant, room, run))


# --- writing -------------------------------------------------------------------


def write(doc: dict, path, format: str = "json") -> list[pathlib.Path]:
    """Write a controller document as ``format``: ``json`` (the document),
    ``python`` (a standalone NumPy module, :func:`to_python`) or ``c`` (a
    C99 source and its header beside it, :func:`to_c`).  Returns the paths
    written."""
    if format not in FORMATS:
        raise UserError("format", f"must be one of {FORMATS}, got {format!r}")
    p = pathlib.Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    if format == "json":
        p.write_text(json.dumps(doc, indent=1, allow_nan=False) + "\n", encoding="utf-8")
        return [p]
    if format == "python":
        p.write_text(to_python(doc), encoding="utf-8")
        return [p]
    header = p.with_suffix(".h")
    src, hdr = to_c(doc, header_name=header.name)
    p.write_text(src, encoding="utf-8")
    header.write_text(hdr, encoding="utf-8")
    return [p, header]


def _describe(doc: dict) -> list[str]:
    p = doc.get("provenance", {})
    sim = doc.get("simulator", {})
    lines = [f"gepjax controller (format {FORMAT} version {FORMAT_VERSION}), task {doc['task']!r}"]
    if p:
        lines.append(f"config {p.get('config')!r}, variant {p.get('variant')!r}, room {p.get('room')!r}, run {p.get('run')}, "
                     f"seed {p.get('seed')}, fitness {p.get('fitness')} of {p.get('max_fitness')}, "
                     f"best first reached in generation {p.get('first_best_generation')}, gepjax {p.get('gepjax_version')}")
    lines.append(f"inputs, in order: {', '.join(doc['inputs'])}")
    lines.append(f"outputs: {', '.join(doc['outputs'])} (raw values)")
    if "max_wheel_speed" in sim:
        mws = sim["max_wheel_speed"]
        lines.append("max_wheel_speed: " + ("none (no clip)" if mws is None else f"{mws} m/s, which the caller applies (clip each output)"))
    for g in doc["genes"]:
        lines.append(f"{g['output']}: {g['expression']}")
    return lines


# --- code generation: Python ---------------------------------------------------


def _pyf(v: float) -> str:
    return f"np.float32({float(np.float32(v))!r})"


def _weighted_sum(node: dict, args: list[str], literal) -> str:
    """``w0 * a0 + w1 * a1 - theta`` with each sign written once (``a - w *
    b`` for a negative weight, ``+ theta`` for a negative threshold: the same
    IEEE result, as negation is exact)."""
    terms = [(r["weight"], f" * {a}") for r, a in zip(node["inputs"], args)] + [(-node["threshold"], "")]
    out = []
    for i, (w, rest) in enumerate(terms):
        w = float(np.float32(w))
        neg = math.copysign(1.0, w) < 0 and w != 0.0
        mag = f"{literal(abs(w))}{rest}"
        out.append(("-" + mag if neg else mag) if i == 0 else (f" - {mag}" if neg else f" + {mag}"))
    return "".join(out)


def _py_node(node: dict, ref) -> str:
    op, a = node["op"], [ref(r) for r in node["inputs"]]
    if op == "neuron":
        e = f"_{node['activation']}({_weighted_sum(node, a, _pyf)})"
        e = f"_sat({e})"
        if node["scaled"]:
            e = f"_sat({_pyf(node['gain'])} * {e} + {_pyf(node['offset'])})"
        return e
    if op == "iflte":
        return f"np.where({a[0]} <= {a[1]}, {a[2]}, {a[3]})"
    if op == "div":
        return f"_div({a[0]}, {a[1]})"
    if op == "sqrt":
        return f"np.sqrt(np.abs({a[0]}))"
    sym = {"add": "+", "sub": "-", "mul": "*"}[op]
    return f"_sat({a[0]} {sym} {a[1]})"


def to_python(doc: dict) -> str:
    """A standalone Python module (NumPy only) defining
    ``controller(readings)``: ``(T,) -> (n_outputs,)`` or ``(N, T) -> (N,
    n_outputs)`` float32.  It checks its test vectors when imported.

    Examples:
        >>> src = to_python(example_document())
        >>> ns = {}
        >>> exec(compile(src, "controller.py", "exec"), ns)
        >>> [round(float(v), 3) for v in ns["controller"]([0.5] * 8)]
        [0.5, -0.7]
    """
    check_document(doc, "controller")
    ev = doc["evaluation"]
    col = {n: i for i, n in enumerate(doc["inputs"])}
    lines = ['"""' + "\n".join(_describe(doc)) + "\n\nGenerated by ``gepjax export --format python``; needs only NumPy.", '"""', "",
             "import numpy as np", "",
             f"INPUTS = {list(doc['inputs'])!r}", f"OUTPUTS = {list(doc['outputs'])!r}",
             f"SATURATION = np.float32({SATURATION!r})",
             f"RAMP_LAMBDA = {_pyf(ev['ramp_lambda'])}", f"RAMP_EPS = {_pyf(ev['ramp_eps'])}",
             f"DIV_EPS = {_pyf(PROTECTED_DIV_EPS)}", "_ONE = np.float32(1.0)", "_ZERO = np.float32(0.0)", "",
             "",
             "def _sat(v):",
             "    return np.clip(v, -SATURATION, SATURATION)",
             "",
             "",
             "def _linear(x):",
             "    return x",
             "",
             "",
             "def _ramp(x):  # equation (5)",
             "    return np.where(x >= RAMP_EPS, RAMP_LAMBDA, np.where(x <= -RAMP_EPS, -RAMP_LAMBDA, x))",
             "",
             "",
             "def _logistic(x):  # equation (6), increasing",
             "    with np.errstate(over='ignore'):",
             "        return _ONE / (_ONE + np.exp(-x))",
             "",
             "",
             "def _hyperbolic(x):  # equation (7)",
             "    return np.float32(2.0) * _logistic(x) - _ONE",
             "",
             "",
             "def _step(x):",
             "    return np.where(x >= _ZERO, _ONE, _ZERO)",
             "",
             "",
             "def _div(a, b):  # protected division",
             "    small = np.abs(b) < DIV_EPS",
             "    return _sat(np.where(small, _ONE, a / np.where(small, _ONE, b)))",
             ""]
    for g, gene in enumerate(doc["genes"]):

        def ref(r):
            return f"x[:, {col[r['terminal']]}]" if "terminal" in r else f"v{r['node']}"

        lines += ["", f"def _gene{g}(x):", f'    """{gene["output"]}: {gene.get("expression", "")}"""']
        for node in sorted(gene["nodes"], key=lambda n: -n["position"]):
            lines.append(f"    v{node['position']} = {_py_node(node, ref)}")
        lines.append(f"    return {ref(gene['root'])}")
        lines.append("")
    n = len(doc["inputs"])
    tv = doc["test_vectors"]
    lines += [
        "",
        "def controller(readings):",
        f'    """({n},) inputs ({", ".join(doc["inputs"])}) -> ({len(doc["genes"])},) outputs '
        f'({", ".join(doc["outputs"])}), or (N, {n}) -> (N, {len(doc["genes"])}); float32."""',
        "    x = np.asarray(readings, np.float32)",
        "    single = x.ndim == 1",
        "    x = np.atleast_2d(x)",
        f"    if x.ndim != 2 or x.shape[1] != {n}:",
        f"        raise ValueError('readings must have shape ({n},) or (N, {n}), got %s' % (np.shape(readings),))",
        "    x = _sat(x)",
        "    out = np.stack([" + ", ".join(f"np.broadcast_to(_gene{g}(x), x.shape[:1])" for g in range(len(doc["genes"]))) + "], axis=-1)",
        "    out = out.astype(np.float32)",
        "    return out[0] if single else out",
        "",
        "",
        f"TEST_INPUTS = {tv['inputs']!r}",
        f"TEST_OUTPUTS = {tv['outputs']!r}",
        "",
        "",
        "def self_test():",
        f'    """Raise if the test vectors are not reproduced within {RTOL:g} relative."""',
        "    got = controller(np.asarray(TEST_INPUTS, np.float32)).astype(np.float64)",
        "    want = np.asarray(TEST_OUTPUTS, np.float64)",
        f"    bad = ~(np.abs(got - want) <= {RTOL!r} * np.maximum(1.0, np.abs(want)))",
        "    if bad.any():",
        "        i = int(np.argwhere(bad.any(axis=-1))[0, 0])",
        "        raise RuntimeError('test vector %d: got %s, expected %s' % (i, got[i].tolist(), want[i].tolist()))",
        "",
        "",
        "self_test()",
        "",
    ]
    return "\n".join(lines)


# --- code generation: C99 ------------------------------------------------------


def _cf(v: float) -> str:
    v = float(np.float32(v))
    if v == 0.0:
        return "0.0f"
    s = f"{v:.9g}"
    if "e" not in s and "." not in s:
        s += ".0"
    return s + "f"


def _c_node(node: dict, ref, ev: dict) -> str:
    op, a = node["op"], [ref(r) for r in node["inputs"]]
    if op == "neuron":
        s = _weighted_sum(node, a, _cf)
        act = node["activation"]
        if act == "linear":
            e = f"gepjax_sat({s})"
        elif act == "ramp":
            e = f"gepjax_sat(gepjax_ramp({s}, {_cf(ev['ramp_lambda'])}, {_cf(ev['ramp_eps'])}))"
        else:
            e = f"gepjax_sat(gepjax_{act}({s}))"
        if node["scaled"]:
            e = f"gepjax_sat({_cf(node['gain'])} * {e} + {_cf(node['offset'])})"
        return e
    if op == "iflte":
        return f"(({a[0]}) <= ({a[1]}) ? ({a[2]}) : ({a[3]}))"
    if op == "div":
        return f"gepjax_div({a[0]}, {a[1]})"
    if op == "sqrt":
        return f"sqrtf(fabsf({a[0]}))"
    sym = {"add": "+", "sub": "-", "mul": "*"}[op]
    return f"gepjax_sat({a[0]} {sym} {a[1]})"


# The C helpers, guarded so that several exported controllers can share one
# translation unit (#include the .c files one after the other).
_C_HELPERS = f"""#ifndef GEPJAX_CONTROLLER_HELPERS
#define GEPJAX_CONTROLLER_HELPERS
/* Saturation (2^100), the activations of equations (4)-(7) and the step,
   protected division: as gepjax.activations computes them, in float. */
#define GEPJAX_SATURATION {_cf(SATURATION)}
#define GEPJAX_DIV_EPS {_cf(PROTECTED_DIV_EPS)}
static inline float gepjax_sat(float v)
{{
    return v > GEPJAX_SATURATION ? GEPJAX_SATURATION : (v < -GEPJAX_SATURATION ? -GEPJAX_SATURATION : v);
}}
static inline float gepjax_ramp(float x, float lam, float eps) {{ return x >= eps ? lam : (x <= -eps ? -lam : x); }}
static inline float gepjax_logistic(float x) {{ return 1.0f / (1.0f + expf(-x)); }}
static inline float gepjax_hyperbolic(float x) {{ return 2.0f * gepjax_logistic(x) - 1.0f; }}
static inline float gepjax_step(float x) {{ return x >= 0.0f ? 1.0f : 0.0f; }}
static inline float gepjax_div(float a, float b) {{ return fabsf(b) < GEPJAX_DIV_EPS ? 1.0f : gepjax_sat(a / b); }}
#endif
"""


def _refs(gene: dict) -> list[dict]:
    """Every terminal reference of a gene (its root included)."""
    refs = [gene["root"]] + [r for n in gene["nodes"] for r in n["inputs"]]
    return [r for r in refs if "terminal" in r]


def to_c(doc: dict, name: str = "gepjax_controller", header_name: str | None = None) -> tuple[str, str]:
    """A dependency-free C99 source (only ``<math.h>``) and its header:
    ``void NAME(const float in[T], float out[G])`` and ``int
    NAME_self_test(void)`` (the number of test vectors not reproduced; 0
    when all are).

    Args:
        doc: the controller document.
        name: the C function name (a C identifier).
        header_name: the header file the source includes (default ``NAME.h``).

    Returns:
        ``(source, header)``.
    """
    check_document(doc, "controller")
    if not name.isidentifier() or not name.isascii():
        raise UserError("name", f"must be a C identifier, got {name!r}")
    header_name = header_name or f"{name}.h"
    ev = doc["evaluation"]
    T, G = len(doc["inputs"]), len(doc["genes"])
    col = {n: i for i, n in enumerate(doc["inputs"])}
    comment = "\n".join(" * " + line.replace("*/", "* /") for line in _describe(doc))
    guard = "".join(c if c.isalnum() else "_" for c in header_name.upper())
    header = "\n".join([
        "/*", comment, " */", f"#ifndef {guard}", f"#define {guard}", "",
        f"/* in: {T} inputs ({', '.join(doc['inputs'])}); out: {G} outputs ({', '.join(doc['outputs'])}). */",
        f"void {name}(const float in[{T}], float out[{G}]);", "",
        f"/* Evaluates the {len(doc['test_vectors']['inputs'])} recorded test vectors; returns how many are not",
        f"   reproduced within {RTOL:g} * max(1, |expected|) (0: the build agrees with gepjax). */",
        f"int {name}_self_test(void);", "", f"#endif /* {guard} */", ""])
    out = ["/*", comment, " *", " * Generated by `gepjax export --format c`: C99, only <math.h>; float arithmetic.",
           " * Several exported controllers may share one translation unit (the helpers are guarded).", " */",
           "#include <math.h>", f'#include "{header_name}"', "", _C_HELPERS]
    out += [f"void {name}(const float in[{T}], float out[{G}])", "{"]
    read = {col[r["terminal"]] for gene in doc["genes"] for r in _refs(gene)}
    out += [f"    const float x{i} = gepjax_sat(in[{i}]); /* {n} */" for i, n in enumerate(doc["inputs"]) if i in read]
    if not read:
        out.append("    (void)in;")
    for g, gene in enumerate(doc["genes"]):

        def ref(r, g=g):
            return f"x{col[r['terminal']]}" if "terminal" in r else f"g{g}_v{r['node']}"

        text = f"{gene['output']}: {gene.get('expression', '')}".replace("*/", "* /").replace("/*", "/ *")
        out.append(f"    /* {text} */")
        for node in sorted(gene["nodes"], key=lambda n: -n["position"]):
            out.append(f"    const float g{g}_v{node['position']} = {_c_node(node, ref, ev)};")
        out.append(f"    out[{g}] = {ref(gene['root'])};")
    out += ["}", ""]
    tv = doc["test_vectors"]
    n = len(tv["inputs"])
    rows_in = ",\n".join("    {" + ", ".join(_cf(v) for v in row) + "}" for row in tv["inputs"])
    rows_out = ",\n".join("    {" + ", ".join(_cf(v) for v in row) + "}" for row in tv["outputs"])
    out += [f"static const float {name}_test_in[{n}][{T}] = {{", rows_in, "};",
            f"static const float {name}_test_out[{n}][{G}] = {{", rows_out, "};", "",
            f"int {name}_self_test(void)", "{", "    int bad = 0, i, k;", f"    float y[{G}];",
            f"    for (i = 0; i < {n}; ++i) {{", f"        {name}({name}_test_in[i], y);",
            f"        for (k = 0; k < {G}; ++k) {{",
            f"            const float e = {name}_test_out[i][k];",
            f"            if (!(fabsf(y[k] - e) <= {_cf(RTOL)} * fmaxf(1.0f, fabsf(e)))) {{ ++bad; break; }}",
            "        }", "    }", "    return bad;", "}", ""]
    return "\n".join(out), header


# --- command line -------------------------------------------------------------------


def _cmd_export(args) -> int:
    fmt = args.format
    doc = export_document(args.results_dir, args.variant, args.room, args.run)
    if args.output:
        path = pathlib.Path(args.output)
    else:
        from gepjax.experiments.names import safe_name

        p = doc["provenance"]
        stem = f"controller_{safe_name(p['variant'])}_{safe_name(p['room'])}_run{p['run']}"
        path = pathlib.Path(args.results_dir) / (stem + SUFFIX[fmt])
    for written in write(doc, path, fmt):
        print(written)
    p = doc["provenance"]
    print(f"{p['variant']} / {p['room']} / run {p['run']}: fitness {p['fitness']:g} of {p['max_fitness']:g}, "
          f"first reached in generation {p['first_best_generation']}")
    return 0


def add_cli(subparsers) -> None:
    """Add ``gepjax export`` to the command line."""
    p = subparsers.add_parser("export", help="write an evolved controller as JSON, standalone Python or C")
    p.add_argument("results_dir", help="a results folder written by `gepjax sweep`")
    p.add_argument("--variant", default=None, help="variant label (default: the best run's)")
    p.add_argument("--room", default=None, help="training room (default: the best run's)")
    p.add_argument("--run", type=int, default=None, help="run index (default: the best run)")
    p.add_argument("--format", choices=FORMATS, default="json", help="json (default), python (NumPy only) or c (C99)")
    p.add_argument("-o", "--output", default=None, help="output file (default RESULTS_DIR/controller_<variant>_<room>_run<K>.<ext>)")
    p.set_defaults(fn=_cmd_export, cpu_devices=None, coordinator=None, num_processes=None, process_id=None,
                   compile_cache=None)


__all__ = ["Controller", "FORMAT", "FORMAT_VERSION", "ResultsFolder", "check_document", "controller_document",
           "export_document", "load_controller", "networks", "run_network", "to_c", "to_python", "write"]
