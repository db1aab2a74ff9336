"""What every peer comparison shares: timing, the Wilson interval, the
two-sided Fisher test, success curves, CSV/Markdown tables, figures and
``run.json`` (the versions of every package and the machine)."""

from __future__ import annotations

import csv
import dataclasses
import importlib.metadata
import io
import json
import math
import os
import pathlib
import platform
import subprocess
import time
from typing import Any, Sequence

import numpy as np

PACKAGES = (
    "gepjax",
    "jax",
    "jaxlib",
    "numpy",
    "scipy",
    "matplotlib",
    "geppy",
    "deap",
    "evosax",
    "gymnax",
    "flax",
    "optax",
    "chex",
)


class Timer:
    """Wall seconds of a ``with`` block (``perf_counter``), in ``.seconds``."""

    def __enter__(self):
        self._t = time.perf_counter()
        return self

    def __exit__(self, *exc):
        self.seconds = time.perf_counter() - self._t


def wilson(k: int, n: int, z: float = 1.959964) -> tuple[float, float]:
    """The 95 % Wilson score interval of ``k`` successes in ``n`` trials."""
    if n == 0:
        return (0.0, 1.0)
    p = k / n
    d = 1 + z * z / n
    c = (p + z * z / (2 * n)) / d
    h = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / d
    return (max(0.0, c - h), min(1.0, c + h))


def fisher(k1: int, n1: int, k2: int, n2: int) -> float:
    """Two-sided Fisher exact test of ``k1/n1`` against ``k2/n2`` (p-value)."""
    from scipy.stats import fisher_exact

    return float(fisher_exact([[k1, n1 - k1], [k2, n2 - k2]], alternative="two-sided")[1])


def success_curve(first: np.ndarray, n_points: int) -> np.ndarray:
    """Fraction of runs succeeded by each of ``n_points`` generations, from
    each run's first successful generation (-1: never)."""
    first = np.asarray(first)
    g = np.arange(n_points)
    return ((first[None, :] >= 0) & (first[None, :] <= g[:, None])).mean(axis=1)


def first_success(best: np.ndarray, level: float) -> np.ndarray:
    """``(runs,)`` first generation whose best-so-far reaches ``level`` (-1:
    never), from ``best (runs, G)``."""
    hit = np.maximum.accumulate(np.asarray(best, np.float64), axis=1) >= level
    return np.where(hit.any(axis=1), hit.argmax(axis=1), -1)


def fmt(x, digits: int = 3) -> str:
    """A number for a table: integers as is, floats to ``digits`` significant
    digits, non-finite as ``nan``/``inf``."""
    if isinstance(x, (bool, np.bool_)):
        return str(bool(x))
    if isinstance(x, (int, np.integer)):
        return str(int(x))
    if isinstance(x, (float, np.floating)):
        if not math.isfinite(x):
            return str(float(x))
        return f"{x:.{digits}g}"
    return str(x)


@dataclasses.dataclass
class Table:
    """A table of one comparison: written as CSV (full precision) and as
    Markdown (short numbers)."""

    header: list[str]
    rows: list[list[Any]]

    def csv(self) -> str:
        buf = io.StringIO()
        w = csv.writer(buf, lineterminator="\n")
        w.writerow(self.header)
        for r in self.rows:
            w.writerow([repr(float(x)) if isinstance(x, (float, np.floating)) else x for x in r])
        return buf.getvalue()

    def markdown(self) -> str:
        lines = ["| " + " | ".join(self.header) + " |", "|" + "---|" * len(self.header)]
        lines += ["| " + " | ".join(fmt(x) for x in r) + " |" for r in self.rows]
        return "\n".join(lines) + "\n"

    def write(self, out: pathlib.Path, stem: str, title: str, notes: str = "") -> None:
        (out / f"{stem}.csv").write_text(self.csv(), encoding="utf-8")
        text = f"# {title}\n\n{self.markdown()}"
        if notes:
            text += f"\n{notes.strip()}\n"
        (out / f"{stem}.md").write_text(text, encoding="utf-8")


def versions() -> dict[str, str | None]:
    """Installed version of every package the comparisons use (``None``: absent)."""
    out = {}
    for p in PACKAGES:
        try:
            out[p] = importlib.metadata.version(p)
        except importlib.metadata.PackageNotFoundError:
            out[p] = None
    return out


def machine() -> dict[str, Any]:
    """The machine: platform, Python, CPU count and model, JAX devices."""
    model = None
    try:
        text = subprocess.run(["lscpu"], capture_output=True, text=True, timeout=10).stdout
        model = next((ln.split(":", 1)[1].strip() for ln in text.splitlines() if ln.startswith("Model name")), None)
    except (OSError, subprocess.SubprocessError):
        pass
    import jax

    return {
        "platform": platform.platform(),
        "python": platform.python_version(),
        "cpu_count": os.cpu_count(),
        "cpu_model": model,
        "jax_devices": [str(d) for d in jax.devices()],
    }


def write_json(path: pathlib.Path, payload: dict) -> None:
    path.write_text(json.dumps(payload, indent=2, sort_keys=True, default=_plain) + "\n", encoding="utf-8")


def _plain(x):
    if isinstance(x, np.ndarray):
        return x.tolist()
    if isinstance(x, np.generic):
        return x.item()
    if dataclasses.is_dataclass(x):
        return dataclasses.asdict(x)
    return str(x)


def figure(path: pathlib.Path, panels: Sequence[tuple[str, str, dict[str, tuple[np.ndarray, np.ndarray]]]]) -> None:
    """One PNG with a panel per ``(title, x label, {series: (x, y)})``; y is
    the fraction of runs succeeded."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    n = len(panels)
    cols = min(n, 3)
    rows = math.ceil(n / cols)
    fig, axes = plt.subplots(rows, cols, figsize=(4.2 * cols, 3.2 * rows), squeeze=False)
    for ax, (title, xlabel, series) in zip(axes.flat, panels):
        for label, (x, y) in series.items():
            ax.step(x, y, where="post", label=label)
        ax.set_title(title, fontsize=9)
        ax.set_xlabel(xlabel)
        ax.set_ylabel("runs succeeded")
        ax.set_ylim(-0.02, 1.02)
        ax.legend(fontsize=7)
    for ax in list(axes.flat)[n:]:
        ax.axis("off")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
