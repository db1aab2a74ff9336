"""The notebooks run top to bottom with the settings saved in them (nbclient),
sharing the tests' compile cache; the paper notebook reads a small results
folder made here (``GEPJAX_RESULTS``).  The committed notebooks carry no
error outputs and no machine paths."""

from __future__ import annotations

import json
import pathlib
import re
import time

import pytest

from ._tiny import tiny_results

ROOT = pathlib.Path(__file__).resolve().parents[2]
NOTEBOOKS = ("quickstart.ipynb", "paper.ipynb", "your-room.ipynb")
MACHINE_PATH = re.compile(r"(/work/|/tmp/|/home/|/root/|/Users/|[A-Za-z]:\\\\)")


def _cache_dir() -> str:
    import jax

    return str(jax.config.jax_compilation_cache_dir or "")


def _outputs_text(nb) -> list[tuple[int, str, str]]:
    out = []
    for i, cell in enumerate(nb["cells"]):
        for o in cell.get("outputs", []):
            text = o.get("text", "")
            if isinstance(text, list):
                text = "".join(text)
            data = o.get("data", {})
            shown = ""
            for kind in ("text/plain", "text/markdown"):
                v = data.get(kind, "")
                shown += "".join(v) if isinstance(v, list) else v
            out.append((i, o.get("output_type", ""), text + shown + "".join(o.get("traceback", []))))
    return out


@pytest.mark.parametrize("name", NOTEBOOKS)
def test_committed_notebook_is_clean(name):
    nb = json.loads((ROOT / "notebooks" / name).read_text())
    for i, kind, text in _outputs_text(nb):
        assert kind != "error", f"{name} cell {i} holds an error output"
        assert not MACHINE_PATH.search(text), f"{name} cell {i} output shows a machine path"
    assert nb["metadata"]["kernelspec"]["name"] == "python3"


def test_notebooks_run_top_to_bottom(tmp_path_factory, monkeypatch):
    nbformat = pytest.importorskip("nbformat")
    nbclient = pytest.importorskip("nbclient")
    pytest.importorskip("ipykernel")
    results = tiny_results(tmp_path_factory)
    monkeypatch.setenv("GEPJAX_RESULTS", str(results))
    if _cache_dir():
        monkeypatch.setenv("GEPJAX_JAX_CACHE", _cache_dir())
    times = {}
    t_all = time.perf_counter()
    for name in NOTEBOOKS:
        nb = nbformat.read(ROOT / "notebooks" / name, as_version=4)
        t0 = time.perf_counter()
        client = nbclient.NotebookClient(
            nb, timeout=600, kernel_name="python3", resources={"metadata": {"path": str(ROOT / "notebooks")}}
        )
        client.execute()  # raises CellExecutionError on the first failing cell
        times[name] = time.perf_counter() - t0
        outs = _outputs_text(nb)
        assert not [o for o in outs if o[1] == "error"], name
        images = [o for c in nb["cells"] for o in c.get("outputs", []) if "image/png" in o.get("data", {})]
        assert images, f"{name} shows no picture"
        if name == "paper.ipynb":
            text = "".join(t for _, _, t in outs)
            assert "ours env1" in text and "paper env1" in text  # Table IV side by side
            assert "gepnn-ramp" in text and "mogep" in text
        if name == "your-room.ipynb":
            text = "".join(t for _, _, t in outs)
            assert "MapError" in text and "best fitness per run" in text
    total = time.perf_counter() - t_all
    print("notebook run times (s):", {k: round(v, 1) for k, v in times.items()}, "total", round(total, 1))
    assert total < 240, times
