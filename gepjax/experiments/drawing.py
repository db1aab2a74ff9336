"""Drawings of evolved controllers, in the manner of the paper's Figures 1-3.

A GEP-NN gene is drawn as its network: neurons as nodes labelled with their
function (D, T, Q) and activation, each neuron's threshold beside it, the
weights on the edges, the sensor inputs along the bottom and the wheel the
gene drives at the top.  An IFLTE (moGEP) gene is drawn as its expression
tree, the edges marked with the argument they fill in ``a <= b ? c : d``.
The genes of a chromosome stand side by side, left wheel first.

Built with matplotlib's object API (``matplotlib.figure.Figure`` and the
Agg canvas): no pyplot, no change of the user's backend.

Examples:
    >>> from gepjax.experiments.export import Controller, example_document
    >>> fig = plot_network(Controller(example_document()))
    >>> [ax.get_title() for ax in fig.axes]
    ['gene 1: left wheel', 'gene 2: right wheel']
"""

from __future__ import annotations

import os
import pathlib
import textwrap

from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from gepjax.errors import UserError

NEURON_COLOR = "#fde9c9"
IFLTE_COLOR = "#e4dcf3"
SENSOR_COLOR = "#cfe3f7"
WHEEL_COLOR = "#d9ead3"
ARITH_COLOR = "#eeeeee"
EDGE_COLOR = "0.35"
ARG_NAMES = "abcd"
WHEELS = {"v_left": "left wheel", "v_right": "right wheel"}


def _genes_of(obj) -> tuple[list[dict], list[str]]:
    """(gene dicts, input names) of a Controller, a document, a path, a gene
    dict or a list of gene dicts."""
    from gepjax.experiments.export import Controller, load_controller

    if isinstance(obj, (str, os.PathLike)):
        obj = load_controller(pathlib.Path(obj))
    if isinstance(obj, Controller):
        obj = obj.document
    if isinstance(obj, dict) and "genes" in obj:
        return list(obj["genes"]), list(obj["inputs"])
    if isinstance(obj, dict) and "nodes" in obj:
        return [obj], []
    if isinstance(obj, (list, tuple)) and obj and all(isinstance(g, dict) and "nodes" in g for g in obj):
        return list(obj), []
    raise UserError("controller", "plot_network takes a Controller, a controller document or file, or a gene of one "
                    f"(a dict with 'nodes' and 'root'), got {type(obj).__name__}")


def _children(gene: dict) -> dict:
    return {n["position"]: n for n in gene["nodes"]}


def _is_network(gene: dict) -> bool:
    return any(n["op"] == "neuron" for n in gene["nodes"])


def _layout_network(gene: dict, order: list[str]):
    """Neuron positions ``{position: (x, y)}`` (a tidy tree in which every
    sensor input takes a slot), sensor positions ``{name: (x, 0)}`` along the
    bottom (each under the middle of the slots that read it, kept apart by
    one unit), the wheel's height and the panel width."""
    nodes = _children(gene)
    depth, slots = {}, [0]
    xs: dict[int, float] = {}
    reads: dict[str, list[int]] = {}

    def visit(p, d):
        depth[p] = d
        at = []
        for r in nodes[p]["inputs"]:
            if "node" in r:
                visit(r["node"], d + 1)
                at.append(xs[r["node"]])
            else:
                reads.setdefault(r["terminal"], []).append(slots[0])
                at.append(slots[0])
                slots[0] += 1
        xs[p] = sum(at) / len(at)

    root = gene["root"]
    if "node" in root:
        visit(root["node"], 0)
    else:
        reads[root["terminal"]] = [0]
        slots[0] = 1
    rank = {t: i for i, t in enumerate(order)}
    sensors = sorted(reads, key=lambda t: (sum(reads[t]) / len(reads[t]), rank.get(t, len(rank))))
    sx = []
    for t in sensors:  # in slot order, at least one unit apart
        x = sum(reads[t]) / len(reads[t])
        sx.append(x if not sx else max(x, sx[-1] + 1.0))
    shift = max(0.0, (sx[-1] - (slots[0] - 1)) / 2) if sx else 0.0  # re-centre what spilled to the right
    sx = [x - shift for x in sx]
    lo = min([0.0] + sx)
    width = max(slots[0], (max(sx) - lo + 1) if sx else 1, 1)
    max_depth = max(depth.values(), default=-1)
    pos = {p: (x - lo + 0.5, 1 + (max_depth - depth[p]) * 1.3) for p, x in xs.items()}
    spos = {t: (x - lo + 0.5, 0.0) for t, x in zip(sensors, sx)}
    top = 1 + (max_depth + 1) * 1.3 if depth else 1.3
    return pos, spos, top, width


def _layout_tree(gene: dict):
    """Every node of the expression tree, leaves included: ``{key: (x, y)}``
    with keys ``("node", position)`` or ``("leaf", i)``; labels; edges."""
    nodes = _children(gene)
    pos, labels, edges, slots = {}, {}, [], [0]

    def visit(ref, d):
        if "terminal" in ref:
            key = ("leaf", slots[0])
            pos[key] = (slots[0] + 0.5, -d)
            labels[key] = ref["terminal"]
            slots[0] += 1
            return key
        p = ref["node"]
        key = ("node", p)
        kids = [visit(r, d + 1) for r in nodes[p]["inputs"]]
        pos[key] = (sum(pos[k][0] for k in kids) / len(kids), -d)
        labels[key] = nodes[p]["symbol"]
        for i, k in enumerate(kids):
            edges.append((key, k, i, nodes[p]["op"]))
        return key

    root = visit(gene["root"], 0)
    return pos, labels, edges, root, max(slots[0], 1)


def _edge(ax, a, b, label=None, frac=0.5, rad=0.0, fontsize=7):
    """An arrow from ``b`` (the input) to ``a`` (the node reading it), bent
    by ``rad`` (matplotlib's ``arc3``), with ``label`` on the curve at
    ``frac`` of the way from ``a``."""
    ax.annotate("", xy=a, xytext=b, zorder=1,
                arrowprops=dict(arrowstyle="-|>", color=EDGE_COLOR, lw=1.0, shrinkA=11, shrinkB=15, mutation_scale=9,
                                connectionstyle=f"arc3,rad={rad}"))
    if label is not None:
        # the arc is a quadratic Bezier from b to a with control point
        # m + rad * (dy, -dx), (dx, dy) = a - b
        dx, dy = a[0] - b[0], a[1] - b[1]
        cx, cy = (a[0] + b[0]) / 2 + rad * dy, (a[1] + b[1]) / 2 - rad * dx
        t = 1.0 - frac
        x = (1 - t) ** 2 * b[0] + 2 * t * (1 - t) * cx + t**2 * a[0]
        y = (1 - t) ** 2 * b[1] + 2 * t * (1 - t) * cy + t**2 * a[1]
        ax.text(x, y, label, ha="center", va="center", fontsize=fontsize, zorder=3, color="0.1",
                bbox=dict(boxstyle="round,pad=0.12", fc="white", ec="none", alpha=0.9))


def _box(ax, xy, text, color, style="round,pad=0.35", fontsize=8, **kw):
    ax.text(xy[0], xy[1], text, ha="center", va="center", fontsize=fontsize, zorder=4,
            bbox=dict(boxstyle=style, fc=color, ec="0.25", lw=0.9), **kw)


def _wheel_name(name: str) -> str:
    return WHEELS.get(name, name)


def _draw_network(ax, gene: dict, order: list[str], digits: int) -> float:
    nodes = _children(gene)
    pos, spos, top, width = _layout_network(gene, order)

    def at(ref):
        return spos[ref["terminal"]] if "terminal" in ref else pos[ref["node"]]

    wheel = (at(gene["root"])[0], top)
    _edge(ax, wheel, at(gene["root"]))
    for p, node in nodes.items():
        seen: dict[tuple, int] = {}
        keys = [("t", r["terminal"]) if "terminal" in r else ("n", r["node"]) for r in node["inputs"]]
        for r, key in zip(node["inputs"], keys):
            m, k = keys.count(key), seen.get(key, 0)
            seen[key] = k + 1
            rad = 0.0 if m == 1 else 0.5 * (k - (m - 1) / 2)  # repeated inputs: one arc each
            w = r.get("weight")
            _edge(ax, pos[p], at(r), None if w is None else f"{w:.{digits}f}", frac=0.5 if "node" in r else 0.68,
                  rad=rad)
    for p, node in nodes.items():
        if node["op"] == "neuron":
            base = node["symbol"].split("-")[0]
            act = node.get("activation", "") + (", scaled" if node.get("scaled") else "")
            _box(ax, pos[p], f"{base}  {act}\nθ = {node['threshold']:.{digits}f}", NEURON_COLOR, fontsize=7.5)
        else:
            _box(ax, pos[p], node["symbol"], ARITH_COLOR)
    for s, xy in spos.items():
        _box(ax, xy, s, SENSOR_COLOR, style="square,pad=0.35")
    _box(ax, wheel, _wheel_name(gene.get("output", "output")), WHEEL_COLOR)
    ax.set_xlim(-0.2, width + 0.2)
    ax.set_ylim(-0.6, top + 0.6)
    return width


def _draw_tree(ax, gene: dict) -> float:
    pos, labels, edges, root, width = _layout_tree(gene)
    wheel = (pos[root][0], 1.0)
    _edge(ax, wheel, pos[root])
    for parent, child, i, op in edges:
        name = ARG_NAMES[i] if op == "iflte" and i < 4 else None
        _edge(ax, pos[parent], pos[child], name, frac=0.45, fontsize=7.5)
    for key, xy in pos.items():
        if key[0] == "leaf":
            _box(ax, xy, labels[key], SENSOR_COLOR, style="square,pad=0.3", fontsize=7.5)
        else:
            _box(ax, xy, labels[key], IFLTE_COLOR, fontsize=7.5)
    _box(ax, wheel, _wheel_name(gene.get("output", "output")), WHEEL_COLOR)
    depth = -min(y for _, y in pos.values())
    ax.set_xlim(-0.1, width + 0.1)
    ax.set_ylim(-depth - 0.6, 1.6)
    if any(op == "iflte" for *_, op in edges):
        ax.text(0.0, 1.5, "IFLTE(a, b, c, d) = c if a <= b else d", fontsize=7, va="top", color="0.3")
    return width


def plot_network(controller_or_gene, *, digits: int = 2, title: str | None = None, karva: bool = True,
                 height: float = 3.6) -> Figure:
    """Draw a controller's genes: GEP-NN genes as networks (the paper's
    Figures 1-3), IFLTE genes as expression trees, side by side.

    Args:
        controller_or_gene: a :class:`~gepjax.experiments.export.Controller`,
            a controller document (dict) or JSON file, one gene of a document
            (``doc["genes"][0]``) or a list of them.
        digits: decimals of weights and thresholds.
        title: the figure's title (default: the controller's provenance).
        karva: write each gene's Karva string under its panel.
        height: inches.

    Returns:
        A :class:`matplotlib.figure.Figure` (with an Agg canvas:
        ``fig.savefig(path)`` works; Jupyter shows it inline).

    Examples:
        >>> from gepjax.experiments.export import example_document
        >>> fig = plot_network(example_document()["genes"][0])
        >>> len(fig.axes)
        1
    """
    genes, order = _genes_of(controller_or_gene)
    if title is None and not isinstance(controller_or_gene, (list, tuple)):
        doc = _doc_of(controller_or_gene)
        p = doc.get("provenance", {}) if doc else {}
        if p:
            title = (f"{p.get('variant')} trained in {p.get('room')}, run {p.get('run')}: fitness "
                     f"{p.get('fitness', float('nan')):g} of {p.get('max_fitness', float('nan')):g}")
    widths = []
    for g in genes:
        widths.append(max(2.0, _layout_network(g, order)[3] if _is_network(g) else _layout_tree(g)[4]))
    fig = Figure(figsize=(max(3.2, 1.15 * sum(widths) + 0.6 * len(genes)), height), layout="constrained")
    FigureCanvasAgg(fig)
    axes = fig.subplots(1, len(genes), squeeze=False, width_ratios=widths)[0]
    for i, (ax, gene) in enumerate(zip(axes, genes)):
        if _is_network(gene) or "node" not in gene["root"]:
            _draw_network(ax, gene, order, digits)
        else:
            _draw_tree(ax, gene)
        ax.set_axis_off()
        ax.set_title(f"gene {i + 1}: {_wheel_name(gene.get('output', 'output'))}", fontsize=9)
        if karva and gene.get("karva"):
            ax.text(0.5, -0.02, "\n".join(textwrap.wrap(gene["karva"], 64)), transform=ax.transAxes, ha="center",
                    va="top", fontsize=6, family="monospace", color="0.3")
    if title:
        fig.suptitle(title, fontsize=9)
    return fig


def _doc_of(obj):
    from gepjax.experiments.export import Controller

    if isinstance(obj, Controller):
        return obj.document
    if isinstance(obj, dict) and "genes" in obj:
        return obj
    if isinstance(obj, (str, os.PathLike)):
        from gepjax.experiments.export import load_controller

        return load_controller(obj).document
    return None


def save_network(controller_or_gene, path, dpi: int = 120, **kw) -> pathlib.Path:
    """Write :func:`plot_network` to ``path`` (PNG, SVG, PDF, ...)."""
    fig = plot_network(controller_or_gene, **kw)
    fig.savefig(path, dpi=dpi)
    return pathlib.Path(path)


__all__ = ["plot_network", "save_network"]
