"""Drawings of evolved controllers, in the manner of the paper's Figures 1-3.

A GEP-NN gene is drawn as its network: neurons as boxes labelled with their
function (D, T, Q), activation and threshold θ, the weights on the edges, the
sensor inputs along the bottom and the wheel the gene drives at the top.  An
IFLTE (moGEP) gene is drawn as its expression tree, the edges marked with the
argument they fill in ``a <= b ? c : d``.  The genes of a chromosome stand
side by side, left wheel first, wrapping onto a new row past ``max_width``;
a legend under them spells out every symbol drawn.

Every text is 9 points or more, and the figure grows with the trees (in
inches: the layout is computed in inches from measured text sizes, each edge
label placed where it meets no other box), so that every label reads at
100 % zoom and no two labels overlap.

Built with matplotlib's object API (``matplotlib.figure.Figure`` and the
Agg canvas): no pyplot, no change of the user's backend.

Examples:
    >>> from gepjax.experiments.export import Controller, example_document
    >>> fig = plot_network(Controller(example_document()))
    >>> [ax.get_title() for ax in fig.axes]
    ['gene 1: left wheel', 'gene 2: right wheel']
"""

from __future__ import annotations

import functools
import os
import pathlib
import textwrap
from typing import NamedTuple

from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.patches import FancyArrowPatch, FancyBboxPatch, Patch

from gepjax.errors import UserError

NEURON_COLOR = "#fde9c9"
IFLTE_COLOR = "#e4dcf3"
SENSOR_COLOR = "#cfe3f7"
WHEEL_COLOR = "#d9ead3"
ARITH_COLOR = "#eeeeee"
EDGE_COLOR = "0.35"
ARG_NAMES = "abcd"
WHEELS = {"v_left": "left wheel", "v_right": "right wheel"}
SENSORS = {
    "F": "front",
    "FL": "front-left",
    "L": "left",
    "BL": "back-left",
    "B": "back",
    "BR": "back-right",
    "R": "right",
    "FR": "front-right",
}
ARITHMETIC = {
    "add": "+ add",
    "sub": "- subtract",
    "mul": "* multiply",
    "div": "/ protected division",
    "sqrt": "Q square root",
}
FONT = 9.0  # points, every text of a drawing
PAD = 0.05  # inches between a box's text and its edge
GAP = 0.3  # inches between two boxes of one level
LABEL_PAD = 0.02  # inches around an edge label's text
MARGIN = 0.15  # inches around the figure's contents
TITLE_H = 0.32  # inches above a panel for its title
NODE_FRACS = (0.5, 0.4, 0.6, 0.3, 0.7, 0.35, 0.65, 0.25, 0.75, 0.2, 0.8)
LEAF_FRACS = (0.68, 0.6, 0.76, 0.52, 0.84, 0.45, 0.9, 0.38, 0.3)


class Box(NamedTuple):
    """A labelled box, its centre and full size (text and padding) in inches."""

    x: float
    y: float
    w: float
    h: float
    text: str
    color: str
    square: bool = False

    def rect(self, grow: float = 0.0) -> tuple[float, float, float, float]:
        return (
            self.x - self.w / 2 - grow,
            self.y - self.h / 2 - grow,
            self.x + self.w / 2 + grow,
            self.y + self.h / 2 + grow,
        )


class Edge(NamedTuple):
    """An arrow from box ``child`` (the input) to box ``parent`` (the node
    reading it), bent by ``rad`` (matplotlib's ``arc3``); ``label`` placed at
    the first of ``fracs`` (of the way from the parent) where it is clear."""

    parent: int
    child: int
    rad: float = 0.0
    label: str | None = None
    fracs: tuple[float, ...] = NODE_FRACS


class Panel(NamedTuple):
    """One gene, laid out: boxes, edges and placed edge labels in inches,
    ``x`` from 0 to ``w`` and ``y`` from ``y0`` to ``y1``; ``clear`` is False
    when some label found no free place."""

    boxes: list
    edges: list
    labels: list
    w: float
    y0: float
    y1: float
    karva: str
    title: str
    clear: bool


RULER_DPIS = (72, 100, 110, 120)  # text widths change with the dpi (glyphs hinted to whole pixels): the widest


@functools.lru_cache(maxsize=None)
def _ruler(dpi: int = 72):
    fig = Figure(dpi=dpi)
    return fig, FigureCanvasAgg(fig).get_renderer()


@functools.lru_cache(maxsize=8192)
def text_size(text: str, fontsize: float = FONT, monospace: bool = False) -> tuple[float, float]:
    """The (width, height) of ``text`` in inches, the largest the Agg
    renderer draws it at the usual screen and print dpis."""
    w = h = 0.0
    for dpi in RULER_DPIS:
        fig, renderer = _ruler(dpi)
        t = fig.text(0, 0, text, fontsize=fontsize, family="monospace" if monospace else None)
        bb = t.get_window_extent(renderer)
        t.remove()
        w, h = max(w, float(bb.width) / dpi), max(h, float(bb.height) / dpi)
    return w, h


def _box(x, y, text, color, square=False) -> Box:
    w, h = text_size(text)
    return Box(x, y, w + 2 * PAD, h + 2 * PAD, text, color, square)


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
    raise UserError(
        "controller",
        "plot_network takes a Controller, a controller document or file, or a gene of one "
        f"(a dict with 'nodes' and 'root'), got {type(obj).__name__}",
    )


def _children(gene: dict) -> dict:
    return {n["position"]: n for n in gene["nodes"]}


def _is_network(gene: dict) -> bool:
    return any(n["op"] == "neuron" for n in gene["nodes"]) or "node" not in gene["root"]


def _wheel_name(name: str) -> str:
    return WHEELS.get(name, name)


def _node_text(node: dict, digits: int) -> tuple[str, str]:
    """A node's label and box colour."""
    if node["op"] == "neuron":
        lines = [f"{node['symbol'].split('-')[0]}  {node.get('activation', '')}".rstrip()]
        if node.get("scaled"):
            lines.append("scaled")
        lines.append(f"θ = {node['threshold']:.{digits}f}")
        return "\n".join(lines), NEURON_COLOR
    return node["symbol"], IFLTE_COLOR if node["op"] == "iflte" else ARITH_COLOR


def _tidy(gene: dict, digits: int, spread: float, leaf_box: bool):
    """A tidy tree in inches: every subtree gets a span at least as wide as
    its own box and its children's spans together, so no two boxes of a level
    meet.  Returns the node boxes (``{position: Box}``, y = -depth), the
    leaves (``[(terminal, x, depth, weight, parent position)]``) and the
    width."""
    nodes = _children(gene)
    gap = GAP * spread
    spans: dict[int, float] = {}

    def leaf_w(ref):
        label = ref["terminal"] if leaf_box else f"{ref.get('weight', 0.0):.{digits}f}"
        return text_size(label)[0] + 2 * PAD + gap

    def span(ref):
        if "terminal" in ref:
            return leaf_w(ref)
        p = ref["node"]
        if p not in spans:
            own = _box(0, 0, *_node_text(nodes[p], digits)).w + gap
            spans[p] = max(own, sum(span(r) for r in nodes[p]["inputs"]))
        return spans[p]

    boxes: dict[int, Box] = {}
    leaves: list = []

    def place(ref, x0, d, parent):
        if "terminal" in ref:
            x = x0 + span(ref) / 2
            leaves.append((ref["terminal"], x, d, ref.get("weight"), parent))
            return x
        p = ref["node"]
        inputs = nodes[p]["inputs"]
        left = x0 + (span(ref) - sum(span(r) for r in inputs)) / 2
        xs = []
        for r in inputs:
            xs.append(place(r, left, d + 1, p))
            left += span(r)
        b = _box(0, -d, *_node_text(nodes[p], digits))
        half = b.w / 2 + gap / 2
        x = min(max(sum(xs) / len(xs), x0 + half), x0 + span(ref) - half)
        boxes[p] = b._replace(x=x)
        return x

    place(gene["root"], 0.0, 0, None)
    return boxes, leaves, span(gene["root"])


def _level_h(boxes, spread: float) -> float:
    return max([b.h for b in boxes] + [text_size("F")[1] + 2 * PAD]) + 0.55 * spread


def _plan_network(gene: dict, order: list[str], digits: int, spread: float):
    """Boxes and edges of a GEP-NN gene: neurons by depth, the sensors along
    the bottom (each under the middle of the inputs that read it, kept
    apart), the wheel on top."""
    nodes = _children(gene)
    tree, leaves, width = _tidy(gene, digits, spread, leaf_box=False)
    max_depth = max((-b.y for b in tree.values()), default=-1)
    level = _level_h(tree.values(), spread)
    rank = {t: i for i, t in enumerate(order)}
    reads: dict[str, list[float]] = {}
    for t, x, *_ in leaves:
        reads.setdefault(t, []).append(x)
    names = sorted(reads, key=lambda t: (sum(reads[t]) / len(reads[t]), rank.get(t, len(rank))))
    sensors, want = [], []
    for t in names:  # in order, kept apart, then shifted back by the mean push
        b = _box(sum(reads[t]) / len(reads[t]), 0.0, t, SENSOR_COLOR, square=True)
        want.append(b.x)
        if sensors:
            b = b._replace(x=max(b.x, sensors[-1].x + (sensors[-1].w + b.w) / 2 + GAP * spread))
        sensors.append(b)
    shift = sum(b.x - w for b, w in zip(sensors, want)) / len(sensors)
    sensors = [b._replace(x=b.x - shift) for b in sensors]
    boxes = [b._replace(y=(max_depth + b.y + 1) * level) for b in tree.values()]
    index = {p: i for i, p in enumerate(tree)}
    s_index = {b.text: len(boxes) + i for i, b in enumerate(sensors)}
    boxes += sensors
    top = (max_depth + 1) * level + (0.75 * level if tree else level)
    root = boxes[index[gene["root"]["node"]]] if tree else sensors[0]
    boxes.append(_box(root.x, top, _wheel_name(gene.get("output", "output")), WHEEL_COLOR))
    edges = [Edge(len(boxes) - 1, index[gene["root"]["node"]] if tree else s_index[root.text])]
    for p, node in nodes.items():
        keys = [("t", r["terminal"]) if "terminal" in r else ("n", r["node"]) for r in node["inputs"]]
        seen: dict[tuple, int] = {}
        for r, key in zip(node["inputs"], keys):
            m, k = keys.count(key), seen.get(key, 0)
            seen[key] = k + 1
            rad = 0.0 if m == 1 else 0.5 * (k - (m - 1) / 2)  # repeated inputs: one arc each
            w = r.get("weight")
            child = s_index[r["terminal"]] if "terminal" in r else index[r["node"]]
            edges.append(
                Edge(
                    index[p],
                    child,
                    rad,
                    None if w is None else f"{w:.{digits}f}",
                    LEAF_FRACS if "terminal" in r else NODE_FRACS,
                )
            )
    return boxes, edges, width


def _plan_tree(gene: dict, digits: int, spread: float):
    """Boxes and edges of an expression tree (IFLTE, arithmetic): every
    leaf its own box at its depth, the wheel on top."""
    nodes = _children(gene)
    tree, leaves, width = _tidy(gene, digits, spread, leaf_box=True)
    level = _level_h(tree.values(), spread)
    boxes = [b._replace(y=b.y * level) for b in tree.values()]
    index = {p: i for i, p in enumerate(tree)}
    edges = []
    for t, x, d, *_ in leaves:
        boxes.append(_box(x, -d * level, t, SENSOR_COLOR, square=True))
    root = boxes[index[gene["root"]["node"]]]
    leaf_at = iter(range(len(tree), len(boxes)))
    leaf_of = {}

    def walk(p):  # the leaves in the order _tidy placed them
        for r in nodes[p]["inputs"]:
            if "terminal" in r:
                leaf_of[id(r)] = next(leaf_at)
            else:
                walk(r["node"])

    walk(gene["root"]["node"])
    for p, node in nodes.items():
        for i, r in enumerate(node["inputs"]):
            child = leaf_of[id(r)] if "terminal" in r else index[r["node"]]
            name = ARG_NAMES[i] if node["op"] == "iflte" and i < 4 else None
            edges.append(Edge(index[p], child, 0.0, name, (0.45, 0.35, 0.55, 0.28, 0.62)))
    boxes.append(_box(root.x, root.y + 0.75 * level, _wheel_name(gene.get("output", "output")), WHEEL_COLOR))
    edges.insert(0, Edge(len(boxes) - 1, index[gene["root"]["node"]]))
    return boxes, edges, width


def _point(edge: Edge, boxes, frac: float) -> tuple[float, float]:
    """The point ``frac`` of the way from the parent along the arc (a
    quadratic Bezier from child b to parent a, control point m + rad (dy, -dx))."""
    a, b = boxes[edge.parent], boxes[edge.child]
    dx, dy = a.x - b.x, a.y - b.y
    cx, cy = (a.x + b.x) / 2 + edge.rad * dy, (a.y + b.y) / 2 - edge.rad * dx
    t = 1.0 - frac
    return (
        (1 - t) ** 2 * b.x + 2 * t * (1 - t) * cx + t**2 * a.x,
        (1 - t) ** 2 * b.y + 2 * t * (1 - t) * cy + t**2 * a.y,
    )


def _route(boxes, edges) -> list:
    """Each edge bent (a larger ``rad``, either way) until it passes through
    no box but its own two, where some bend does: an edge running behind a
    neuron would seem to start or end there."""
    rects = [b.rect(0.03) for b in boxes]
    out = []
    for e in edges:
        best, hits = e, None
        for bend in (0.0, 0.2, -0.2, 0.35, -0.35, 0.5, -0.5, 0.7, -0.7):
            f = e._replace(rad=e.rad + bend)
            pts = [_point(f, boxes, i / 40) for i in range(1, 40)]
            n = sum(
                any(r[0] < x < r[2] and r[1] < y < r[3] for x, y in pts)
                for k, r in enumerate(rects)
                if k not in (e.parent, e.child)
            )
            if hits is None or n < hits:
                best, hits = f, n
            if n == 0:
                break
        out.append(best)
    return out


def _meets(r, s) -> bool:
    return r[0] < s[2] and s[0] < r[2] and r[1] < s[3] and s[1] < r[3]


def _place_labels(boxes, edges) -> tuple[list, bool]:
    """Each edge label at its first place clear of every box and label placed
    before it, and preferably crossed by no other edge.  Returns the label
    boxes and whether every one found a clear place."""
    taken = [b.rect(0.02) for b in boxes]
    curves = [[_point(e, boxes, i / 40) for i in range(1, 40)] for e in edges]
    labels, clear = [], True
    for k, e in enumerate(edges):
        if e.label is None:
            continue
        w, h = text_size(e.label)
        best, crossed = None, None
        for frac in e.fracs:
            x, y = _point(e, boxes, frac)
            b = Box(x, y, w + 2 * LABEL_PAD, h + 2 * LABEL_PAD, e.label, "white")
            r = b.rect(0.01)
            if any(_meets(r, t) for t in taken):
                continue
            n = sum(any(r[0] < px < r[2] and r[1] < py < r[3] for px, py in c) for j, c in enumerate(curves) if j != k)
            if best is None or n < crossed:
                best, crossed = b, n
            if n == 0:
                break
        if best is None:
            clear = False
            x, y = _point(e, boxes, e.fracs[0])
            best = Box(x, y, w + 2 * LABEL_PAD, h + 2 * LABEL_PAD, e.label, "white")
        labels.append(best)
        taken.append(best.rect(0.02))
    return labels, clear


def _karva_lines(karva: str, width: float) -> str:
    per = max(12, int((width - 2 * MARGIN) / text_size("M" * 20, monospace=True)[0] * 20))
    return "\n".join(textwrap.wrap(karva, per))


def plan_gene(gene: dict, order: list[str], digits: int, spread: float, title: str, karva: bool) -> Panel:
    """One gene laid out in inches (see :class:`Panel`)."""
    if _is_network(gene):
        boxes, edges, _ = _plan_network(gene, order, digits, spread)
    else:
        boxes, edges, _ = _plan_tree(gene, digits, spread)
    edges = _route(boxes, edges)
    labels, clear = _place_labels(boxes, edges)
    pts = [_point(e, boxes, i / 20) for e in edges for i in range(21)]  # the arcs stay inside too
    x0 = min([b.rect()[0] for b in boxes + labels] + [x for x, _ in pts])
    x1 = max([b.rect()[2] for b in boxes + labels] + [x for x, _ in pts])
    w = max(x1 - x0, text_size(title, FONT)[0], 2.8) + 2 * MARGIN
    dx = (w - (x1 - x0)) / 2 - x0
    boxes = [b._replace(x=b.x + dx) for b in boxes]
    labels = [b._replace(x=b.x + dx) for b in labels]
    text = _karva_lines(gene["karva"], w) if karva and gene.get("karva") else ""
    y0 = min([b.rect()[1] for b in boxes + labels] + [y for _, y in pts]) - MARGIN
    if text:
        y0 -= text_size(text, FONT, monospace=True)[1] + 0.05
    y1 = max([b.rect()[3] for b in boxes + labels] + [y for _, y in pts]) + MARGIN
    return Panel(boxes, edges, labels, w, y0, y1, text, title, clear)


def _legend_entries(genes: list[dict], order: list[str]) -> list:
    """The legend's handles: one line for every kind of symbol drawn."""
    nodes = [n for g in genes for n in g["nodes"]]
    neurons = {n["symbol"].split("-")[0]: len(n["inputs"]) for n in nodes if n["op"] == "neuron"}
    out = []
    if neurons:
        syms = sorted(neurons, key=lambda s: (neurons[s], s))
        what = "a neuron" if len(syms) == 1 else "neurons"
        out.append(
            (
                Patch(fc=NEURON_COLOR, ec="0.25"),
                f"{', '.join(syms)}: {what} with "
                f"{', '.join(str(neurons[s]) for s in syms)} inputs, its activation and threshold θ",
            )
        )
    if any("weight" in r for n in nodes for r in n["inputs"]):
        out.append((Line2D([], [], color=EDGE_COLOR, lw=1.0), "arrow: an input, labelled with its weight"))
    if any(n["op"] == "iflte" for n in nodes):
        out.append(
            (Patch(fc=IFLTE_COLOR, ec="0.25"), "IFLTE(a, b, c, d) = c if a <= b else d (the arrows name the arguments)")
        )
    ops = [ARITHMETIC[op] for op in ARITHMETIC if any(n["op"] == op for n in nodes)]
    if ops:
        out.append((Patch(fc=ARITH_COLOR, ec="0.25"), ", ".join(ops)))
    used = {r["terminal"] for n in nodes for r in n["inputs"] if "terminal" in r}
    used |= {g["root"]["terminal"] for g in genes if "terminal" in g["root"]}
    names = [t for t in order if t in used] + sorted(used - set(order))
    if names and all(t in SENSORS for t in names):
        text = "sensors: " + ", ".join(f"{t} {SENSORS[t]}" for t in names)
    else:
        text = "inputs"
    out.append((Patch(fc=SENSOR_COLOR, ec="0.25"), "\n".join(textwrap.wrap(text, 72, break_on_hyphens=False))))
    wheels = all(g.get("output") in WHEELS for g in genes)
    out.append(
        (
            Patch(fc=WHEEL_COLOR, ec="0.25"),
            "the wheel speed the gene sets" if wheels else "the output the gene computes",
        )
    )
    return out


def _legend_size(entries) -> tuple[float, float]:
    w = h = 0.0
    for dpi in RULER_DPIS:
        fig, renderer = _ruler(dpi)
        leg = fig.legend([h for h, _ in entries], [t for _, t in entries], **_LEGEND)
        bb = leg.get_window_extent(renderer)
        leg.remove()
        w, h = max(w, float(bb.width) / dpi), max(h, float(bb.height) / dpi)
    return w, h


_LEGEND = dict(fontsize=FONT, frameon=False, loc="lower center", handlelength=1.6, borderaxespad=0.0, borderpad=0.2)


def _rows(panels: list[Panel], max_width: float) -> list[list[Panel]]:
    rows: list[list[Panel]] = [[]]
    for p in panels:
        if rows[-1] and sum(q.w for q in rows[-1]) + p.w > max_width:
            rows.append([])
        rows[-1].append(p)
    return rows


def _draw_panel(ax, panel: Panel) -> None:
    patches = []
    for b in panel.boxes:
        x0, y0, x1, y1 = b.rect()
        style = f"square,pad={PAD}" if b.square else f"round,pad={PAD}"
        patch = FancyBboxPatch(
            (x0 + PAD, y0 + PAD),
            x1 - x0 - 2 * PAD,
            y1 - y0 - 2 * PAD,
            boxstyle=style,
            fc=b.color,
            ec="0.25",
            lw=0.9,
            zorder=4,
        )
        ax.add_patch(patch)
        patches.append(patch)
        ax.text(b.x, b.y, b.text, ha="center", va="center", fontsize=FONT, zorder=5, linespacing=1.15)
    for e in panel.edges:
        a, c = panel.boxes[e.parent], panel.boxes[e.child]
        ax.add_patch(
            FancyArrowPatch(
                (c.x, c.y),
                (a.x, a.y),
                arrowstyle="-|>",
                mutation_scale=10,
                color=EDGE_COLOR,
                lw=1.0,
                connectionstyle=f"arc3,rad={e.rad}",
                patchA=patches[e.child],
                patchB=patches[e.parent],
                shrinkA=1,
                shrinkB=1,
                zorder=1,
            )
        )
    for b in panel.labels:
        ax.text(
            b.x,
            b.y,
            b.text,
            ha="center",
            va="center",
            fontsize=FONT,
            zorder=3,
            color="0.1",
            bbox=dict(boxstyle=f"round,pad={LABEL_PAD * 72 / FONT:.3f}", fc="white", ec="none", alpha=0.9),
        )
    if panel.karva:
        ax.text(
            panel.w / 2,
            panel.y0 + MARGIN / 2,
            panel.karva,
            ha="center",
            va="bottom",
            fontsize=FONT,
            family="monospace",
            color="0.3",
            linespacing=1.15,
            multialignment="left",
        )
    ax.set_xlim(0, panel.w)
    ax.set_ylim(panel.y0, panel.y1)
    ax.set_axis_off()
    ax.set_title(panel.title, fontsize=FONT + 1, pad=4)


def _figure(panels: list[Panel], entries, title: str | None, max_width: float) -> Figure:
    """Panels in rows (tops aligned), the legend below them, the title on
    top; sizes in inches."""
    rows = [[p._replace(y0=p.y1 - max(q.y1 - q.y0 for q in r)) for p in r] for r in _rows(panels, max_width)]
    lw, lh = _legend_size(entries)
    tw = text_size(title, FONT + 1)[0] if title else 0.0
    width = max([sum(p.w for p in r) for r in rows] + [lw, tw]) + 2 * MARGIN
    heights = [TITLE_H + max(p.y1 - p.y0 for p in r) for r in rows]
    top = MARGIN + (text_size(title, FONT + 1)[1] + 0.1 if title else 0.0)
    height = top + sum(heights) + 0.15 + lh + MARGIN
    fig = Figure(figsize=(width, height), dpi=110)
    FigureCanvasAgg(fig)
    y = height - top
    for row, h in zip(rows, heights):
        x = (width - sum(p.w for p in row)) / 2
        for p in row:
            ph = p.y1 - p.y0
            ax = fig.add_axes((x / width, (y - TITLE_H - ph) / height, p.w / width, ph / height))
            _draw_panel(ax, p)
            x += p.w
        y -= h
    fig.legend(
        [h for h, _ in entries],
        [t for _, t in entries],
        bbox_to_anchor=(0.5, MARGIN / height),
        bbox_transform=fig.transFigure,
        **_LEGEND,
    )
    if title:
        fig.suptitle(title, fontsize=FONT + 1, y=1.0 - MARGIN / height, va="top")
    return fig


def plot_network(
    controller_or_gene, *, digits: int = 2, title: str | None = None, karva: bool = True, max_width: float = 11.0
) -> Figure:
    """Draw a controller's genes: GEP-NN genes as networks (the paper's
    Figures 1-3), IFLTE genes as expression trees, side by side, with a
    legend of the symbols drawn.

    Args:
        controller_or_gene: a :class:`~gepjax.experiments.export.Controller`,
            a controller document (dict) or JSON file, one gene of a document
            (``doc["genes"][0]``) or a list of them.
        digits: decimals of weights and thresholds.
        title: the figure's title (default: the controller's provenance).
        karva: write each gene's Karva string under its panel.
        max_width: inches of genes side by side before the next gene starts
            a new row (the figure's size follows the trees: about 1 inch per
            level and per few inputs, the text 9 points).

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
            title = (
                f"{p.get('variant')} trained in {p.get('room')}, run {p.get('run')}: fitness "
                f"{p.get('fitness', float('nan')):g} of {p.get('max_fitness', float('nan')):g}"
            )
    titles = [f"gene {i + 1}: {_wheel_name(g.get('output', 'output'))}" for i, g in enumerate(genes)]
    for spread in (1.0, 1.3, 1.7, 2.2, 2.9, 3.8):  # wider until every edge label has a clear place
        panels = [plan_gene(g, order, digits, spread, t, karva) for g, t in zip(genes, titles)]
        if all(p.clear for p in panels):
            break
    return _figure(panels, _legend_entries(genes, order), title, max_width)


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


def save_network(controller_or_gene, path, dpi: int = 110, **kw) -> pathlib.Path:
    """Write :func:`plot_network` to ``path`` (PNG, SVG, PDF, ...)."""
    fig = plot_network(controller_or_gene, **kw)
    fig.savefig(path, dpi=dpi)
    return pathlib.Path(path)


__all__ = ["plot_network", "save_network", "text_size"]
