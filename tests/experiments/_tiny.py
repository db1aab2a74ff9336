"""A tiny robot results folder, made once per test session and shared by the
export, evaluate, drawing and notebook tests: two variants (GEP-NN ramp and
moGEP), one room, two runs of a few generations, three virtual seconds,
sensors refreshed at 3 Hz (simbad's schedule) and wheels clipped to 1 m/s
so that those simulator fields travel through the export."""

from __future__ import annotations

import os
import pathlib

TINY_CONFIG = {
    "name": "tiny",
    "rooms": ["env1"],
    "runs": 2,
    "generations": 4,
    "population": 10,
    "seconds": 3.0,
    "chunk": 4,
    "sensor_hz": 3,
    "max_wheel_speed": 1.0,
    "variants": [{"label": "gepnn-ramp", "activation": "ramp"}, {"label": "mogep", "function_set": "iflte"}],
}


def tiny_results(tmp_path_factory) -> pathlib.Path:
    """The folder, built on first use in the session's base temp folder;
    under pytest-xdist in the folder above the workers' own, under a file
    lock, so that the workers build it once between them."""
    from filelock import FileLock

    base = pathlib.Path(tmp_path_factory.getbasetemp())
    if os.environ.get("PYTEST_XDIST_WORKER"):
        base = base.parent  # shared by this session's workers
    d = base / "tiny_results"
    with FileLock(str(d) + ".lock"):
        if not (d / "summary.json").is_file():
            import gepjax

            gepjax.sweep(dict(TINY_CONFIG), out=d, progress=False)
    return d
