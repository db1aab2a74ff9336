"""Config field declarations and their validators.

A :class:`Field` is one flat TOML key: its default, its validator (value ->
normalised value, or :class:`ConfigError` naming the key), a one-line doc and
whether it may hold a list (a vmapped sweep axis).  The config's own fields
are declared in :mod:`gepjax.experiments.config`; a problem declares the
fields it adds (the robot's sensing and motion) with the same type, in its
own module, and the config collects them.  Normalised values are hashable
(lists become tuples, ints in float fields become floats), so a config is
hashable and compares by value.
"""

from __future__ import annotations

import dataclasses
import difflib
import math
import re
from collections.abc import Sequence
from typing import Any, Callable

from gepjax import _checks
from gepjax.errors import SpecError


class ConfigError(SpecError):
    """A config key is unknown or holds a bad value; ``key`` (= ``field``)
    names it."""

    def __init__(self, key: str, message: str):
        self.key = key
        super().__init__(key, message)


@dataclasses.dataclass(frozen=True)
class Field:
    """One config field: a flat TOML key.

    Attributes:
        name: the key.
        default: its default (already normalised).
        check: ``check(key, value) -> normalised value``; raises
            :class:`ConfigError` naming ``key``.
        doc: one line for ``config.toml`` and ``field_docs()``.
        sweep: whether a list makes it a vmapped sweep axis (it must change
            no array shape).
        list_valued: whether one value is itself a list (rooms, ranges).
        pair: whether one value is a pair (a list of pairs is an axis).
    """

    name: str
    default: Any
    check: Callable
    doc: str
    sweep: bool = False
    list_valued: bool = False
    pair: bool = False


def _is_int(v) -> bool:
    return isinstance(v, int) and not isinstance(v, bool)


def _is_num(v) -> bool:
    return (isinstance(v, (int, float))) and not isinstance(v, bool)


def _int(low: int | None = None, high: int | None = _checks.INT32_MAX):
    # The default bound is the engine's int32: counts, sizes and indices
    # beyond it would overflow inside the compiled program.
    def check(key, v):
        return _checks.integer(key, v, low, high, ConfigError)

    check.kind = "integer" + (f" >= {low}" if low is not None else "")
    return check


def _float(low: float | None = None, *, strict: bool = False):
    def check(key, v):
        if not _is_num(v):
            raise ConfigError(key, f"must be a number, got {v!r}")
        v = _checks.float32(key, v, ConfigError)  # the simulator and the engine compute in float32
        if low is not None and (v <= low if strict else v < low):
            raise ConfigError(key, f"must be {'>' if strict else '>='} {low}, got {v!r}")
        return v

    check.kind = "number" + (f" {'>' if strict else '>='} {low}" if low is not None else "")
    return check


def _rate(key, v):
    if not _is_num(v) or not 0.0 <= float(v) <= 1.0:
        raise ConfigError(key, f"must be a probability in [0, 1], got {v!r}")
    return _checks.float32(key, v, ConfigError)


_rate.kind = "probability in [0, 1]"


def _enum(choices: Sequence[str]):
    def check(key, v):
        if v not in choices:
            hint = difflib.get_close_matches(str(v), choices, n=1)
            extra = f" (did you mean {hint[0]!r}?)" if hint else ""
            raise ConfigError(key, f"must be one of {tuple(choices)}, got {v!r}{extra}")
        return v

    check.kind = " | ".join(repr(c) for c in choices)
    return check


def _bool(key, v):
    if not isinstance(v, bool):
        raise ConfigError(key, f"must be true or false, got {v!r}")
    return v


_bool.kind = "true | false"


def _str(key, v):
    if not isinstance(v, str):
        raise ConfigError(key, f"must be a string, got {v!r}")
    return v


_str.kind = "string"


def _name(key, v):
    # The name becomes a folder (results/<name>): keep it a plain file name.
    if not isinstance(v, str) or not re.fullmatch(r"[A-Za-z0-9][A-Za-z0-9._+-]*", v):
        raise ConfigError(key, f"must be a plain file name (letters, digits, . _ + -), got {v!r}")
    return v


_name.kind = "file name"


def _names():
    def check(key, v):
        if isinstance(v, str) and v:
            v = (v,)  # one name: a one-element list
        if isinstance(v, str) or not isinstance(v, Sequence) or not v:
            raise ConfigError(key, f"must be a non-empty list of strings, got {v!r}")
        if not all(isinstance(x, str) and x for x in v):
            raise ConfigError(key, f"must be a list of non-empty strings, got {v!r}")
        if len(set(v)) != len(v):
            raise ConfigError(key, f"must not repeat a name, got {list(v)}")
        return tuple(v)

    check.kind = "list of strings"
    return check


def _lengths(key, v):
    if isinstance(v, int) and not isinstance(v, bool):
        v = (v,)
    if isinstance(v, str) or not isinstance(v, Sequence) or not v or not all(_is_int(x) and x >= 1 for x in v):
        raise ConfigError(key, f"must be a non-empty list of transposon lengths (integers >= 1), got {v!r}")
    if len(set(v)) != len(v):
        raise ConfigError(key, f"must not repeat a length, got {list(v)}")
    return tuple(int(x) for x in v)


_lengths.kind = "list of integers >= 1"


def _range(key, v):
    if isinstance(v, str) or not isinstance(v, Sequence) or len(v) != 2 or not all(_is_num(x) for x in v):
        raise ConfigError(key, f"must be a pair [low, high] of numbers, got {v!r}")
    lo, hi = float(v[0]), float(v[1])
    if not (math.isfinite(lo) and math.isfinite(hi)):
        raise ConfigError(key, f"must be finite, got {v!r}")
    if not lo < hi:
        raise ConfigError(key, f"must be [low, high] with low < high (range reversed or empty), got {list(v)}")
    return _checks.float32_range(key, lo, hi, ConfigError)


_range.kind = "[low, high]"


def _thresholds(key, v):
    if v == "evolved":
        return v
    if _is_num(v) and math.isfinite(float(v)):
        return _checks.float32(key, v, ConfigError)
    raise ConfigError(
        key, f"must be 'evolved' (a Dt domain) or a number (a fixed threshold, Ferreira's 1.0), got {v!r}"
    )


_thresholds.kind = "'evolved' | number"


def _optional(inner, none_word: str = "none"):
    def check(key, v):
        if v is None or v == none_word:
            return None
        return inner(key, v)

    check.kind = f"{none_word!r} | {getattr(inner, 'kind', '?')}"
    return check


_MUTATION_RE = re.compile(r"^\s*(\d+(?:\.\d*)?)\s*/\s*L\s*$")


def _mutation(key, v):
    if isinstance(v, str):
        m = _MUTATION_RE.match(v)
        if not m:
            raise ConfigError(
                key, f"must be a probability in [0, 1] or 'k/L' (e.g. '2/L', L = chromosome length), got {v!r}"
            )
        return v.replace(" ", "")
    return _rate(key, v)


_mutation.kind = "'2/L' | probability in [0, 1]"
