"""Drawings: ``gepjax.plot_network`` (GEP-NN genes as networks, IFLTE genes
as expression trees, the wheels named) and the trajectory pictures of
``sims.wallfollow.render`` (metres, a legend), all with matplotlib's object
API and without touching the user's backend."""

from __future__ import annotations

import itertools
import pathlib
import subprocess
import sys

import numpy as np
import pytest
from matplotlib.figure import Figure

import gepjax
from gepjax import karva
from gepjax.activations import eval_params
from gepjax.experiments import export
from gepjax.experiments.drawing import save_network
from gepjax.genome import GenomeSpec, Population, function_set
from sims.wallfollow import SENSOR_NAMES, load_room

SENSORS = tuple(SENSOR_NAMES)


def _texts(fig):
    return [t.get_text() for ax in fig.axes for t in ax.texts]


@pytest.fixture(scope="module")
def network_doc():
    """A two-level GEP-NN controller: left wheel T(D(F, FL), R, L), right Q(F, FR, B, BR)."""
    spec = GenomeSpec(
        head=2,
        n_genes=2,
        functions=function_set("neural"),
        terminals=SENSORS,
        neural=True,
        has_dt=True,
        weight_array_size=10,
    )
    genes = np.stack(
        [
            karva.parse_gene(spec, "T D R L F FL F F F 0 1 2 3 4 5 6 7 8 9"),
            karva.parse_gene(spec, "Q F FR B BR F F F F 0 1 2 3 4 5 6 7 8 9"),
        ]
    )
    weights = np.linspace(-1.5, 1.8, 20, dtype=np.float32).reshape(2, 10)
    return export.controller_document(
        spec,
        Population(genes, weights),
        eval_params("ramp", spec=spec),
        task="wallfollow",
        inputs=SENSORS,
        outputs=("v_left", "v_right"),
        provenance={"variant": "v", "room": "env1", "run": 0, "fitness": 1.0, "max_fitness": 72.0},
    )


@pytest.fixture(scope="module")
def iflte_doc():
    spec = GenomeSpec(head=2, n_genes=2, functions=function_set("iflte"), terminals=SENSORS)
    genes = np.stack(
        [karva.parse_gene(spec, "IFLTE IFLTE F R L BL B BR FR"), karva.parse_gene(spec, "L F F F F F F F F")]
    )
    return export.controller_document(
        spec,
        Population(genes, np.zeros((2, 0), np.float32)),
        eval_params("linear"),
        task="wallfollow",
        inputs=SENSORS,
        outputs=("v_left", "v_right"),
    )


def test_network_drawing_names_functions_weights_thresholds_sensors_and_wheels(network_doc, tmp_path):
    fig = gepjax.plot_network(export.Controller(network_doc))
    assert isinstance(fig, Figure)
    assert [ax.get_title() for ax in fig.axes] == ["gene 1: left wheel", "gene 2: right wheel"]
    texts = _texts(fig)
    for gene in network_doc["genes"]:
        for node in gene["nodes"]:
            label = [t for t in texts if t.startswith(node["symbol"] + "  ramp\n")]
            assert any(f"θ = {node['threshold']:.2f}" in t for t in label), node
            for r in node["inputs"]:
                assert f"{r['weight']:.2f}" in texts
    for name in ("F", "FL", "R", "L", "FR", "B", "BR", "left wheel", "right wheel"):
        assert name in texts
    # sensors sit at the bottom, the wheels at the top
    ax = fig.axes[0]
    y = {t.get_text(): t.get_position()[1] for t in ax.texts}
    neuron = "D  ramp\nθ = " + f"{network_doc['genes'][0]['nodes'][1]['threshold']:.2f}"
    assert y["F"] == y["R"] < y[neuron] < y["left wheel"]
    p = save_network(network_doc, tmp_path / "net.png")
    assert p.stat().st_size > 5000


def test_iflte_gene_is_an_expression_tree(iflte_doc, tmp_path):
    fig = gepjax.plot_network(iflte_doc)
    texts = _texts(fig)
    assert texts.count("IFLTE") == 2
    assert all(texts.count(a) == 2 for a in "abcd")  # argument names on both IFLTE nodes' edges
    for leaf in ("F", "R", "L", "BL", "B", "BR", "FR"):
        assert leaf in texts
    assert fig.axes[1].get_title() == "gene 2: right wheel" and "L" in [t.get_text() for t in fig.axes[1].texts]
    fig.savefig(tmp_path / "tree.png")
    one = gepjax.plot_network(iflte_doc["genes"][0])
    assert len(one.axes) == 1


def _drawn_texts(fig):
    fig.canvas.draw()
    texts = list(fig.texts) + [t for leg in fig.legends for t in leg.get_texts()]
    for ax in fig.axes:
        texts += list(ax.texts) + [ax.title]
    return [t for t in texts if t.get_visible() and t.get_text().strip()]


def _overlapping_texts(fig) -> list[tuple[str, str]]:
    """Pairs of drawn texts whose extents (as the renderer drew them) meet."""
    renderer = fig.canvas.get_renderer()
    boxes = [(t.get_text(), t.get_window_extent(renderer)) for t in _drawn_texts(fig)]
    return [(a, b) for (a, p), (b, q) in itertools.combinations(boxes, 2) if p.overlaps(q)]


def _readable(fig):
    assert not _overlapping_texts(fig)
    assert min(t.get_fontsize() for t in _drawn_texts(fig)) >= 9.0


def test_legend_names_every_symbol_drawn(network_doc, iflte_doc):
    legend = " ".join(t.get_text() for t in gepjax.plot_network(network_doc).legends[0].get_texts())
    assert "D, T, Q: neurons with 2, 3, 4 inputs" in legend and "threshold θ" in legend and "weight" in legend
    for abbr, name in (("F", "front"), ("FL", "front-left"), ("R", "right"), ("B", "back"), ("BR", "back-right")):
        assert f"{abbr} {name}" in legend
    assert "BL back-left" not in legend  # only the sensors drawn
    legend = " ".join(t.get_text() for t in gepjax.plot_network(iflte_doc).legends[0].get_texts())
    assert "IFLTE(a, b, c, d) = c if a <= b else d" in legend and "neuron" not in legend


def test_drawings_are_readable_and_no_two_texts_overlap(network_doc, iflte_doc):
    for doc in (network_doc, iflte_doc, network_doc["genes"][0]):
        _readable(gepjax.plot_network(doc))


@pytest.mark.parametrize(
    "functions, head, seed",
    [("neural", 5, 0), ("mixed", 6, 1), ("neural", 9, 2), ("iflte", 5, 3), ("arithmetic_sqrt", 6, 4)],
)
def test_random_genomes_draw_without_overlapping_texts(functions, head, seed):
    """A property over random chromosomes: the largest of a few random
    individuals is drawn with every text clear of every other."""
    import jax

    from gepjax.genome import random_population

    neural = functions in ("neural", "mixed")
    spec = GenomeSpec(
        head=head,
        n_genes=2,
        functions=function_set(functions),
        terminals=SENSORS,
        neural=neural,
        has_dt=neural,
        weight_array_size=16 if neural else 0,
    )
    pop = random_population(jax.random.key(seed), spec, 12)
    docs = [
        export.controller_document(
            spec,
            Population(np.asarray(pop.genes[i]), np.asarray(pop.weights[i])),
            eval_params("ramp", spec=spec) if neural else eval_params("linear"),
            task="wallfollow",
            inputs=SENSORS,
            outputs=("v_left", "v_right"),
        )
        for i in range(12)
    ]
    docs.sort(key=lambda d: -sum(len(g["nodes"]) for g in d["genes"]))
    for doc in docs[:2]:
        _readable(gepjax.plot_network(doc))


COMMITTED = pathlib.Path(__file__).resolve().parents[2] / "docs" / "results"


@pytest.mark.parametrize(
    "folder, variants", [("table4", None), ("mixed", None), ("fidelity", ["default[activation=linear]"])]
)
def test_committed_networks_draw_without_overlapping_texts(folder, variants):
    """Every network the report draws for Table IV and the mixed study, and
    the widest of the fidelity study."""
    from gepjax.experiments.export import export_document
    from gepjax.experiments.results import read_results

    d = COMMITTED / folder
    res = read_results(d)
    final = np.asarray(res.best_fitness)[..., -1]
    for v, label in enumerate(res.variants):
        for r, room in enumerate(res.rooms):
            if variants is None or label in variants:
                _readable(gepjax.plot_network(export_document(d, label, room, int(np.argmax(final[v, r])))))


def test_plot_network_rejects_other_objects():
    with pytest.raises(gepjax.UserError, match="plot_network"):
        gepjax.plot_network(42)


def test_trajectory_picture_has_metres_and_a_legend(tmp_path):
    from sims.wallfollow.render import draw_room, save_room_figure

    room = load_room("env1")
    traj = np.stack([np.linspace(1.5, 9.0, 50), np.full(50, 1.5), np.zeros(50)], axis=1)
    ax = draw_room(room, trajectory=traj)
    assert ax.get_xlabel() == "x (m)" and ax.get_ylabel() == "y (m)"
    labels = [t.get_text() for t in ax.get_legend().get_texts()]
    assert labels == ["start", "path", "end", "wall-adjacent cell"]
    assert isinstance(ax.figure, Figure)
    save_room_figure(room, tmp_path / "t.png", trajectory=[traj, traj + [0, 1, 0]])
    assert (tmp_path / "t.png").stat().st_size > 5000


def _paths(n):
    t = np.linspace(0.0, 1.0, 30)
    return [np.stack([2.0 + k + 3 * t, 2.0 + 0.5 * k + np.sin(5 * t), np.zeros(30)], axis=1) for k in range(n)]


def test_each_start_has_its_own_legend_entry_or_a_colour_bar():
    from sims.wallfollow.render import draw_room

    room = load_room("env1")
    ax = draw_room(room, trajectory=_paths(3))
    assert [t.get_text() for t in ax.get_legend().get_texts()] == [
        "start",
        "path 1",
        "path 2",
        "path 3",
        "end",
        "wall-adjacent cell",
    ]
    assert len({ln.get_color() for ln in ax.get_lines()[-3:]}) == 3
    ax = draw_room(room, trajectory=_paths(10))
    labels = [t.get_text() for t in ax.get_legend().get_texts()]
    assert "paths (10, colour bar)" in labels and not any(t.startswith("path ") for t in labels)
    bar = ax.child_axes  # the colour bar, inset beside the room
    assert len(bar) == 1 and "one per start" in bar[0].get_ylabel()
    assert len({tuple(ln.get_color()) for ln in ax.get_lines()[-10:]}) == 10  # ten colours, none repeated


def test_gif_frames_label_the_robot_and_only_the_last_frame_says_end():
    from sims.wallfollow.render import rollout_animation

    fig, update, n = rollout_animation(load_room("env1"), _paths(1)[0], stride=10)
    assert n == 4  # steps 0, 10, 20, 29

    def marker(i):
        update(i)
        return fig.axes[0].get_legend().get_texts()[2].get_text()

    assert [marker(i) for i in range(n)] == ["robot", "robot", "robot", "end"]


def test_importing_and_drawing_keep_the_users_backend(network_doc, tmp_path):
    export.write(network_doc, tmp_path / "c.json")
    code = (
        "import matplotlib; matplotlib.use('pdf')\n"
        "import sims.wallfollow.render as r, gepjax\n"
        "from sims.wallfollow import load_room\n"
        f"r.save_room_figure(load_room('env1'), {str(tmp_path / 'a.png')!r})\n"
        f"gepjax.plot_network({str(tmp_path / 'c.json')!r}).savefig({str(tmp_path / 'b.png')!r})\n"
        "import sys; assert matplotlib.get_backend() == 'pdf', matplotlib.get_backend()\n"
        "print('ok')\n"
    )
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0 and proc.stdout.strip() == "ok", proc.stderr[-2000:]
    assert (tmp_path / "a.png").is_file() and (tmp_path / "b.png").is_file()
