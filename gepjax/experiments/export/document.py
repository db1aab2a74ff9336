"""Building a controller document (see :mod:`.format`) from an evolved
chromosome or from one run of a results folder, and writing it as JSON,
standalone Python or C.
"""

from __future__ import annotations

import json
import math
import pathlib
from typing import Any, Sequence

import numpy as np

from gepjax.errors import UserError

from .csource import to_c
from .evaluator import check_test_vectors, run_network
from .format import (FORMAT, FORMAT_VERSION, FORMATS, MARGIN, N_TEST_VECTORS, PROTECTED_DIV_EPS, RTOL, SATURATION)
from .pysource import to_python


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
        "symbols": "0..F-1 are the functions in order, F..F+T-1 the terminals in order; "
                   "Dw/Dt hold weight-array indices",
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
            s = int(sym[p])  # noqa: B023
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
        raise UserError("combine", f"only controllers with one output per gene (combine = 'multi') can be exported, "
                        f"got {spec.combine!r}")
    if len(outputs) != spec.n_genes:
        raise UserError("genes", f"the problem has {len(outputs)} outputs ({', '.join(outputs)}), "
                        f"the genome {spec.n_genes} genes")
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


def run_document(folder, v: int, r: int, k: int, arrays: dict | None = None) -> dict:
    """The controller document of run ``k`` of variant ``v`` in room ``r`` of
    a :class:`~gepjax.experiments.results.ResultsFolder`."""
    import gepjax
    from gepjax.experiments.build import eval_params_of
    from gepjax.experiments.results import run_best
    from gepjax.genome import Population

    hook = folder.export_hook()
    res = folder.result
    label, room = res.variants[v], res.rooms[r]
    if label not in folder.variants:
        raise UserError("variant", f"{label!r} of summary.json is not a variant of config.toml")
    cfg = folder.variants[label]
    arrs = arrays if arrays is not None else folder.arrays(label)
    hist = res.best_fitness[v, r, k]
    best = float(run_best(hist[None])[0])
    first = int(np.argmax(hist >= best)) if math.isfinite(best) else -1
    seed = cfg.seed
    fields = hook(cfg, room)
    prov = {
        "config": folder.config.name, "variant": label, "room": room,
        "train_rooms": list(fields.get("train_rooms", [room])), "run": k,
        "seed": seed, "run_stream": f"run {k} uses the stream of (seed {seed}, run {k})",
        "fitness": best, "max_fitness": float(res.max_fitness[r]),
        "first_best_generation": first, "generations": res.n_generations,
        "gepjax_version": gepjax.__version__, "results_dir": folder.dir.name,
    }
    ind = Population(arrs["genes"][r, k], arrs["weights"][r, k])
    return controller_document(
        cfg.spec(), ind, eval_params_of(cfg), task=folder.problem.name, inputs=fields["inputs"],
        outputs=fields["outputs"], input_range=fields.get("input_range", (0.0, 1.0)),
        simulator=fields.get("simulator"), provenance=prov, eval_fields=cfg.eval_kwargs() if cfg.neural else None,
    )


# How export_document picks what was not given (the command's help and the
# document's provenance state it).
SELECTION_RULE = ("the highest best fitness over the room's maximum; ties go to the first in the config's order "
                  "of variants, then rooms, then runs")


def export_document(results_dir, variant: str | None = None, room: str | None = None, run: int | None = None) -> dict:
    """The controller document of one run of a results folder.

    Args:
        results_dir: a folder written by ``gepjax sweep``.
        variant, room, run: pick the run; unset ones are chosen by
            :data:`SELECTION_RULE`, which ``provenance["selection"]`` records.

    Raises:
        UserError: not a results folder, a problem without an export hook,
            an unknown variant, room or run, a missing ``best_<variant>.npz``.
    """
    from gepjax.experiments.results import ResultsFolder

    folder = ResultsFolder(results_dir, need_export=True)
    doc = run_document(folder, *folder.select(variant, room, run))
    given = [f"{k} {v!r}" for k, v in (("variant", variant), ("room", room), ("run", run)) if v is not None]
    doc["provenance"]["selection"] = (f"{', '.join(given) or 'nothing'} given; the rest chosen by {SELECTION_RULE}"
                                      if len(given) < 3 else "variant, room and run given")
    return doc


def write(doc: dict, path, format: str = "json") -> list[pathlib.Path]:
    """Write a controller document as ``format``: ``json`` (the document),
    ``python`` (a standalone NumPy module, :func:`to_python`) or ``c`` (a
    C99 source and its header beside it, :func:`to_c`).  Returns the paths
    written."""
    if format not in FORMATS:
        raise UserError("format", f"must be one of {FORMATS}, got {format!r}")
    from gepjax.experiments.safeio import atomic_write_text, check_output_file

    p = check_output_file(path, "output")
    if format == "json":
        atomic_write_text(p, json.dumps(doc, indent=1, allow_nan=False) + "\n")
        return [p]
    if format == "python":
        atomic_write_text(p, to_python(doc))
        return [p]
    header = check_output_file(p.with_suffix(".h"), "output")
    src, hdr = to_c(doc, header_name=header.name)
    atomic_write_text(p, src)
    atomic_write_text(header, hdr)
    return [p, header]


__all__ = ["controller_document", "example_document", "export_document", "networks", "run_document", "write"]
