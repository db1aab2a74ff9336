"""Names made from labels (variants, rooms): file names, one rule for every writer, and the name of a
group of variants in status lines."""

from __future__ import annotations

import hashlib
import pathlib
from typing import Sequence


def safe_name(label: str) -> str:
    """A file-name-safe form of a variant or room label.

    Anything but letters, digits and ``-_.=,`` becomes ``_``.  A room given
    as a map file path is named by its file name plus a short hash of the
    whole path, so two maps of the same name in different folders never
    share a file.

    Examples:
        >>> safe_name("gepnn-ramp")
        'gepnn-ramp'
        >>> safe_name("maps/small.txt")[:10]
        'small.txt_'
    """
    text = str(label)
    is_path = "/" in text or "\\" in text
    base = pathlib.PurePath(text.replace("\\", "/")).name if is_path else text
    out = "".join(ch if ch.isalnum() or ch in "-_.=," else "_" for ch in base)
    if is_path:
        out = f"{out}_{hashlib.sha1(text.encode()).hexdigest()[:6]}"
    return out or "_"


def group_name(labels: Sequence[str], width: int = 48) -> str:
    """The name of a compiled program's variants in its status line and
    progress bar: the one label, every label when they fit in ``width``
    characters, else their count and the first and last."""
    if len(labels) == 1:
        return labels[0]
    every = ", ".join(labels)
    if len(every) <= width:
        return f"{len(labels)} variants: {every}"
    return f"{len(labels)} variants: {labels[0]} ... {labels[-1]}"
