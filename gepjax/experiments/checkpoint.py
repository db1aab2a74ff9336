"""Checkpoints of a sweep: every run's evolutionary state and history, saved
at chunk boundaries so that an interrupted sweep resumes bit-exactly.

Layout: ``<checkpoint_dir>/group<i>/<step>/checkpoint.npz``, one folder per
compiled program (group of variants) and per saved generation count
``step``.  A checkpoint is one uncompressed ``.npz`` (any shape, zero-size
arrays included: moGEP genes carry empty weight arrays) written atomically
(:func:`gepjax.experiments.safeio.atomic_write_bytes`); its zip CRCs catch a
damaged file.  Next to the arrays it holds ``__meta__``, a JSON record of
the step and of the *fingerprint*: every variant's resolved config (except
``generations`` and ``checkpoint_every``, which may change between runs),
the number of runs in the group, a digest of the traced parameters (room
arrays included, so an edited map file is noticed), the gepjax, JAX and
random-stream versions.  A checkpoint resumes only when its fingerprint
equals the sweep's; otherwise :class:`ConfigError` names the first field
that differs.

Only the real runs are stored (not the copies that pad the batch to the
device count), so a checkpoint resumes on any number of devices.  The
:data:`KEEP` newest steps are kept; steps past the one just written (of a
longer run of the same config) are kept too.
"""

from __future__ import annotations

import contextlib
import dataclasses
import hashlib
import json
import pathlib
import shutil
import warnings
import zipfile
from typing import Any

import jax
import numpy as np

from gepjax.experiments._text import fmt_value
from gepjax.experiments.fields import ConfigError
from gepjax.experiments.safeio import atomic_write_bytes, npz_bytes

# The version of the random key schedule (evolve.run_key, the per-generation
# key splits, the draws of every operator and of the task).  Every change of
# it must bump STREAM_VERSION: a checkpoint written under another schedule
# would resume into a run that no uninterrupted run reproduces, so it is
# refused.
STREAM_VERSION = 1
# Checkpoint format version (the layout of checkpoint.npz).
FORMAT_VERSION = 1
# Newest steps kept per group: the newest and one to fall back on.
KEEP = 2
FILE = "checkpoint.npz"
_META = "__meta__"
# Config fields that may differ between the run that wrote a checkpoint and
# the one that resumes it.
# Fields that may change between a sweep and its resume: the length, the
# checkpoint spacing, and fields that only the report or a reader uses.
RESUMABLE_FIELDS = ("generations", "checkpoint_every", "test_rooms", "test_starts", "description")


class CorruptCheckpoint(Exception):
    """A checkpoint file is missing, truncated or damaged."""


def _versions() -> dict[str, Any]:
    import gepjax

    return {"gepjax": gepjax.__version__, "stream": STREAM_VERSION, "format": FORMAT_VERSION, "jax": jax.__version__}


def _json(o):
    return json.loads(json.dumps(o))


def digest(tree) -> str:
    """A SHA-256 hex digest of the leaves of a host pytree (dtype, shape and
    bytes, in tree order).

    Args:
        tree: a pytree of array-likes.

    Returns:
        The hex digest.
    """
    h = hashlib.sha256()
    for leaf in jax.tree.leaves(tree):
        a = np.ascontiguousarray(np.asarray(leaf))
        h.update(f"{a.dtype.str}{a.shape}".encode())
        h.update(a.tobytes())
    return h.hexdigest()


def fingerprint(configs, labels, runs: int, params) -> dict[str, Any]:
    """What a checkpoint must match to be resumed.

    Args:
        configs: the scalar :class:`~gepjax.experiments.config.Config` of
            every variant of the group.
        labels: their labels.
        runs: the number of real (unpadded) runs of the group, all variants
            and rooms together.
        params: the group's traced parameters (host pytree, unpadded).

    Returns:
        A JSON-able dict.
    """
    cfgs = []
    for c in configs:
        d = c.to_dict()
        for k in RESUMABLE_FIELDS:
            d.pop(k, None)
        cfgs.append(d)
    return _json({**_versions(), "labels": list(labels), "configs": cfgs, "instances": int(runs),
                  "params": digest(params)})


def check_fingerprint(stored: dict, current: dict, where: pathlib.Path) -> None:
    """Refuse a checkpoint written by other code or another config.

    Args:
        stored: the fingerprint in the checkpoint.
        current: the sweep's (:func:`fingerprint`).
        where: the checkpoint folder, named in the message.

    Raises:
        ConfigError: one line naming the field that differs and how to go
            on (another folder or ``overwrite=True``).
    """
    fresh = "; resume with the code that wrote it, or start afresh in another folder or with overwrite=True (--overwrite)"
    for k, what in (("format", "checkpoint format"), ("gepjax", "gepjax version"), ("stream", "random-stream version"),
                    ("jax", "JAX version")):
        if stored.get(k) != current[k]:
            raise ConfigError("checkpoint_every", f"the checkpoint in {where} was written with {what} "
                              f"{stored.get(k)}, this is {current[k]}{fresh}")
    other = "; use another checkpoint folder, or overwrite=True (--overwrite) to start afresh"
    if stored.get("labels") != current["labels"]:
        raise ConfigError("variants", f"the checkpoint in {where} holds another config (variants "
                          f"{stored.get('labels')}, the config has {current['labels']}){other}")
    for s, c, label in zip(stored.get("configs", []), current["configs"], current["labels"]):
        for key in list(c) + [k for k in s if k not in c and k not in RESUMABLE_FIELDS]:
            if s.get(key) != c.get(key):
                raise ConfigError(key, f"the checkpoint in {where} holds another config ({label}: {key} = "
                                  f"{fmt_value(s.get(key))} there, {fmt_value(c.get(key))} here){other}")
    if stored.get("instances") != current["instances"]:
        raise ConfigError("runs", f"the checkpoint in {where} holds {stored.get('instances')} runs, "
                          f"the config {current['instances']}{other}")
    if stored.get("params") != current["params"]:
        raise ConfigError("rooms", f"the checkpoint in {where} was written with other task parameters "
                          f"(a map file or room changed since){other}")


def state_arrays(state, n: int) -> dict[str, np.ndarray]:
    """The first ``n`` runs of a host :class:`~gepjax.evolve.State` (key as
    ``key_data``) as flat arrays named ``state/<field>``
    (``state/population/<field>``).

    Args:
        state: a State of numpy arrays with a leading batch axis.
        n: the real runs to keep (the rest pad the batch).

    Returns:
        name -> array.
    """
    out = {}
    for k, v in state._asdict().items():
        if k == "population":
            out.update({f"state/population/{f}": np.asarray(x)[:n] for f, x in v._asdict().items()})
        else:
            out[f"state/{k}"] = np.asarray(v)[:n]
    return out


def state_from_arrays(arrays: dict[str, np.ndarray], batch: int):
    """The inverse of :func:`state_arrays`, padded to ``batch`` runs with
    copies of the last one (the padding of a batch is such copies).

    Args:
        arrays: as written by :func:`state_arrays`.
        batch: the padded batch size.

    Returns:
        A host :class:`~gepjax.evolve.State` with ``key`` as uint32 key data.

    Raises:
        CorruptCheckpoint: when a field is missing.
    """
    from gepjax.evolve import State
    from gepjax.genome import Population

    def get(name):
        if name not in arrays:
            raise CorruptCheckpoint(f"no array {name!r}")
        return pad(arrays[name], batch)

    pop = Population(**{f: get(f"state/population/{f}") for f in Population._fields})
    fields = {f: get(f"state/{f}") for f in State._fields if f != "population"}
    fields["key"] = fields["key"].astype(np.uint32)
    return State(population=pop, **fields)


def pad(x: np.ndarray, batch: int) -> np.ndarray:
    """``x`` with its leading axis padded to ``batch`` by copies of the last row."""
    x = np.asarray(x)
    if len(x) >= batch:
        return x[:batch]
    return np.concatenate([x, np.repeat(x[-1:], batch - len(x), axis=0)])


@dataclasses.dataclass
class Restored:
    """A checkpoint read back: ``step`` generations done, the flat
    ``arrays`` saved with it and its ``meta`` record."""

    step: int
    arrays: dict[str, np.ndarray]
    meta: dict[str, Any]


class GroupCheckpoints:
    """The checkpoints of one group (one compiled program) in ``folder``.

    Args:
        folder: ``<checkpoint_dir>/group<i>``.
    """

    def __init__(self, folder: str | pathlib.Path):
        self.folder = pathlib.Path(folder)

    def steps(self) -> list[int]:
        """The saved steps (generation counts), ascending.

        Returns:
            A sorted list of ints (empty when there is none).
        """
        if not self.folder.is_dir():
            return []
        return sorted(int(p.name) for p in self.folder.iterdir() if p.is_dir() and p.name.isdigit())

    def save(self, step: int, arrays: dict[str, np.ndarray], fp: dict) -> pathlib.Path:
        """Write step ``step`` atomically, then drop old steps (see the module
        docstring).

        Args:
            step: generations done.
            arrays: flat name -> host array.
            fp: the fingerprint (:func:`fingerprint`).

        Returns:
            The file written.
        """
        meta = {"step": int(step), "fingerprint": fp}
        blob = npz_bytes({**arrays, _META: np.frombuffer(json.dumps(meta).encode(), np.uint8)})
        d = self.folder / str(int(step))
        d.mkdir(parents=True, exist_ok=True)
        path = atomic_write_bytes(d / FILE, blob)
        older = [s for s in self.steps() if s < step]
        for s in older[: max(0, len(older) - (KEEP - 1))]:
            shutil.rmtree(self.folder / str(s), ignore_errors=True)
        return path

    def _meta(self, zf: zipfile.ZipFile, step: int) -> dict:
        meta = json.loads(np.lib.format.read_array(zf.open(_META + ".npy")).tobytes().decode())
        if meta.get("step") != step:
            raise CorruptCheckpoint(f"records step {meta.get('step')}")
        return meta

    def read_meta(self, step: int) -> dict:
        """The ``meta`` record of a step, without reading its arrays.

        Raises:
            CorruptCheckpoint: when it cannot be read.
        """
        try:
            with zipfile.ZipFile(self.folder / str(step) / FILE) as zf:
                return self._meta(zf, step)
        except CorruptCheckpoint:
            raise
        except Exception as e:  # zipfile, numpy and json raise many kinds
            raise CorruptCheckpoint(f"{type(e).__name__}: {e}") from None

    def load(self, step: int) -> Restored:
        """Read a step completely (every CRC checked).

        Raises:
            CorruptCheckpoint: when it is missing, truncated or damaged.
        """
        try:
            with zipfile.ZipFile(self.folder / str(step) / FILE) as zf:
                meta = self._meta(zf, step)
                arrays = {}
                for name in zf.namelist():
                    if name != _META + ".npy":
                        with zf.open(name) as fh:
                            arrays[name[: -len(".npy")]] = np.lib.format.read_array(fh, allow_pickle=False)
                            fh.read()  # to the end: the CRC is checked there
        except CorruptCheckpoint:
            raise
        except Exception as e:
            raise CorruptCheckpoint(f"{type(e).__name__}: {e}") from None
        return Restored(step, arrays, meta)

    def resume_point(self, generations: int, fp: dict, overwrite: bool = False) -> Restored | None:
        """The newest intact checkpoint of this config with at most
        ``generations`` generations, or ``None`` to start afresh.

        A damaged step is skipped with a one-line warning (the next older
        one is tried).  Steps past ``generations`` are not used (their final
        state is past the requested end).

        Args:
            generations: the generations the sweep asks for.
            fp: the sweep's fingerprint of this group.
            overwrite: delete checkpoints of another config or code, or past
                ``generations``, instead of refusing.

        Returns:
            The :class:`Restored` checkpoint, or ``None``.

        Raises:
            ConfigError: a checkpoint of another config or code version
                (naming the field), or only checkpoints past ``generations``.
        """
        beyond = []
        for step in reversed(self.steps()):
            try:
                meta = self.read_meta(step)
                try:
                    check_fingerprint(meta["fingerprint"], fp, self.folder)
                except ConfigError:
                    if not overwrite:
                        raise
                    shutil.rmtree(self.folder, ignore_errors=True)
                    return None
                if step > generations:
                    beyond.append(step)
                    continue
                return self.load(step)
            except CorruptCheckpoint as e:
                warnings.warn(f"{self.folder / str(step) / FILE} is damaged ({e}); "
                              "resuming from an older checkpoint", stacklevel=3)
        if beyond:
            if overwrite:
                shutil.rmtree(self.folder, ignore_errors=True)
                return None
            raise ConfigError("generations", f"the checkpoint in {self.folder} is at generation {min(beyond)}, past "
                              f"generations = {generations}; set generations >= {min(beyond)} to finish it "
                              "(the first rows of history.csv are the shorter run), or start afresh in another "
                              "folder or with overwrite=True (--overwrite)")
        return None

    def remove_temporaries(self) -> None:
        """Delete temporary files left by an interrupted save."""
        for p in self.folder.glob("*/.*.tmp-*"):
            with contextlib.suppress(OSError):
                p.unlink()


__all__ = ["STREAM_VERSION", "KEEP", "state_arrays", "state_from_arrays", "pad", "GroupCheckpoints", "Restored", "CorruptCheckpoint", "fingerprint",
           "check_fingerprint", "digest", "RESUMABLE_FIELDS"]
