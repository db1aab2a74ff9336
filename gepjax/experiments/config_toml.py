"""TOML for configs: a config file read into a table, and config values written as TOML literals."""

from __future__ import annotations

import json
import math
import os

try:
    import tomllib
except ModuleNotFoundError:  # Python 3.10 (pyproject: tomli there)
    import tomli as tomllib

from gepjax.experiments import variants as _variants
from gepjax.experiments.fields import ConfigError


def _read_table(path: str) -> dict:
    """The table of a TOML config file (named after its stem when it has no ``name``)."""
    from gepjax.experiments.safeio import MAX_TEXT_BYTES, special_kind

    kind = special_kind(path)  # a FIFO would block the open, /dev/zero never end
    if kind:
        raise ConfigError(path, f"is {kind}, not a config file; give a TOML config file")
    try:
        with open(path, "rb") as fh:
            raw = fh.read(MAX_TEXT_BYTES + 1)
        if len(raw) > MAX_TEXT_BYTES:
            raise ConfigError(path, f"is over {MAX_TEXT_BYTES // 2**20} MiB: not a TOML config file")
    except IsADirectoryError:
        raise ConfigError(path, "is a folder; give a TOML config file (e.g. configs/quick.toml)") from None
    except FileNotFoundError:
        raise ConfigError(path, "no such config file") from None
    except OSError as e:
        raise ConfigError(path, f"cannot be read ({e.strerror or e})") from None
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as e:
        raise ConfigError(path, f"is not a text file (not UTF-8 at byte {e.start}); a config is TOML text") from None
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        raise ConfigError(path, f"not valid TOML: {e}") from None
    data.setdefault("name", os.path.splitext(os.path.basename(path))[0])
    return data


def _plain(v):
    if v is None:
        return "none"
    if isinstance(v, _variants.VariantSpec):
        return {"label": v.label, **{k: _plain(x) for k, x in v.overrides}}
    if isinstance(v, tuple):
        return [_plain(x) for x in v]
    return v


def _toml_value(v) -> str:
    """A TOML literal for the value types configs hold (no TOML-writer
    dependency; strings use JSON escapes, which TOML basic strings accept)."""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        if math.isnan(v):
            return "nan"
        if math.isinf(v):
            return "inf" if v > 0 else "-inf"
        return repr(v)
    if isinstance(v, str):
        return json.dumps(v, ensure_ascii=False)
    if isinstance(v, list):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{" + ", ".join(f"{k} = {_toml_value(x)}" for k, x in v.items()) + "}"
    raise TypeError(f"no TOML literal for {v!r}")
