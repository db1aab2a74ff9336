"""Room names resolved to rooms: built-in maps, generated sets, map files and
folders.

A room selector is one of:

- a built-in name (``BUILTIN_ROOMS``: ``"env1"`` and ``"env2"``, the
  paper's Environments 1 and 2, Table I);
- a generated set ``"generated:<items>"``: comma-separated seeds ``N`` and
  inclusive ranges ``A-B`` (``"generated:0-7"``, ``"generated:0,4,9-11"``),
  rooms of ``generate.py`` named ``generated:<seed>``; seeds are decimal
  digits without leading zeros, ``0`` to ``MAX_SEED`` (the sweep's seed
  range), so that each room has one name;
- a map file, a regular file of at most ``roomcheck.MAX_MAP_BYTES`` (the
  room is named by the file's stem); a path that is a FIFO, a device, a
  broken or looping symbolic link is refused as such, without opening it;
- a folder: its ``*.txt`` entries, sorted by name.

Every room, a ``Room`` given as such included, passes ``roomcheck.check_room``.

This module sits above the map parser (``rooms.py``) and the generator
(``generate.py``), so that the parser knows neither names nor generation.
"""

from __future__ import annotations

import errno
import os
import re
import stat
from importlib import resources
from typing import NamedTuple, Sequence

from .errors import MapError
from .generate import generated_rooms
from .roomcheck import MAX_MAP_BYTES, check_room
from .rooms import Room, room_from_map

BUILTIN_ROOMS = ("env1", "env2")
GENERATED_PREFIX = "generated:"

# Rooms one generated set may name: each is drawn and checked by a rollout of
# the follower, so a set this large already takes minutes
# (``python -m sims.wallfollow.generate`` generates 200).
MAX_GENERATED = 10_000
# Seeds of generated rooms: the range of the sweep's ``seed`` field.
MAX_SEED = 2**32 - 1

Selector = str | os.PathLike


class NamedRoom(NamedTuple):
    """A room and a name that loads it alone again: ``generated:3`` or
    ``folder/room.txt`` for a room of a set; a selector that names one room
    (not a folder) is that room's name; a ``Room`` given as such is named by
    its ``name``."""

    name: str
    room: Room


def load_room(name_or_path: Selector) -> Room:
    """A built-in room (``"env1"``, ``"env2"``), a generated one
    (``"generated:3"``) or a map file's room.  Raises ``MapError``."""
    name = str(name_or_path)
    if name in BUILTIN_ROOMS:
        text = resources.files(__package__).joinpath("maps", f"{name}.txt").read_text()
        return room_from_map(text, name=name)
    if name.startswith(GENERATED_PREFIX):
        seeds = parse_generated(name)
        if len(seeds) != 1:
            raise MapError(f"{name!r} names {len(seeds)} rooms; load_room takes one (use load_rooms for a set)")
        return generated_rooms(seeds)[0]
    return _map_file(name)


def load_rooms(spec: Selector | Room | Sequence[Selector | Room], *, named: bool = False) -> list:
    """The rooms ``spec`` selects, in order.

    Args:
        spec: one selector (see the module docstring) or a sequence of
            selectors and ``Room`` objects (taken as they are).
        named: return :class:`NamedRoom` records (a name that loads each
            room again) instead of bare rooms.

    Returns:
        ``list[Room]``, or ``list[NamedRoom]`` with ``named=True``.

    Raises:
        MapError: an unknown name, a bad generated set, a folder without map
            files, or a malformed map (the message names its row and
            column).
    """
    if isinstance(spec, (str, os.PathLike, Room)):
        spec = [spec]
    if isinstance(spec, (bytes, bytearray)) or not isinstance(spec, Sequence):
        raise MapError(f"rooms must be a room selector or a sequence of them, got {spec!r}")
    out = [nr for item in spec for nr in _selected(item)]
    return out if named else [nr.room for nr in out]


def _selected(item: Selector | Room) -> list[NamedRoom]:
    """The rooms of one selector, named as :class:`NamedRoom` says."""
    if isinstance(item, Room):
        check_room(item)
        return [NamedRoom(item.name, item)]
    if not isinstance(item, (str, os.PathLike)):
        raise MapError(f"a room selector is a name, a path or a Room, got {item!r}")
    name = os.fspath(item)
    if not isinstance(name, str):
        raise MapError(f"a room selector is a name, a path or a Room, got {item!r}")
    if name.startswith(GENERATED_PREFIX):
        rooms = generated_rooms(parse_generated(name))
        if len(rooms) == 1:
            return [NamedRoom(name, rooms[0])]
        return [NamedRoom(r.name, r) for r in rooms]
    if name not in BUILTIN_ROOMS and os.path.isdir(name):
        try:
            entries = os.listdir(name)
        except OSError as e:
            raise MapError(f"folder {name!r} cannot be listed ({e.strerror or e})") from None
        # Every *.txt entry but folders, so that a FIFO or a broken link among
        # the maps is reported, not skipped.
        files = sorted(f for f in entries if f.endswith(".txt") and not os.path.isdir(os.path.join(name, f)))
        if not files:
            raise MapError(f"folder {name!r} holds no map files (*.txt)")
        return [NamedRoom(path, _in_folder(path)) for path in (os.path.join(name, f) for f in files)]
    return [NamedRoom(name, load_room(name))]


def _in_folder(path: str) -> Room:
    """A map file of a folder, its errors naming the file."""
    try:
        return load_room(path)
    except MapError as e:
        raise MapError(f"{path}: {e}") from None


_FILE_KINDS = (
    (stat.S_ISDIR, "a folder"),
    (stat.S_ISFIFO, "a FIFO (named pipe)"),
    (stat.S_ISCHR, "a character device"),
    (stat.S_ISBLK, "a block device"),
    (stat.S_ISSOCK, "a socket"),
)


def _map_file(path: str) -> Room:
    """The room of the map file ``path``; what the path is is checked (by
    ``os.stat``) before it is opened, so a FIFO cannot block the read."""
    if "\0" in path:
        raise MapError(f"room {path!r}: a file name cannot hold a NUL character")
    try:
        info = os.stat(path)
    except OSError as e:
        if e.errno == errno.ELOOP:
            raise MapError(f"{path!r} is a symbolic link loop, not a map file") from None
        if e.errno == errno.ENOENT and os.path.islink(path):
            target = os.readlink(path)
            raise MapError(f"{path!r} is a broken symbolic link (its target {target!r} does not exist)") from None
        if e.errno in (errno.ENOENT, errno.ENOTDIR):
            raise MapError(
                f"unknown room {path!r}: not one of {BUILTIN_ROOMS}, not 'generated:N' and no such file"
            ) from None
        raise MapError(f"room {path!r} cannot be read ({e.strerror or e})") from None
    for test, kind in _FILE_KINDS:
        if test(info.st_mode):
            raise MapError(f"{path!r} is {kind}, not a map file (a regular text file)")
    if info.st_size > MAX_MAP_BYTES:
        raise MapError(f"map file {path!r} is {info.st_size} bytes, more than the {MAX_MAP_BYTES} a map may take")
    try:
        # Non-blocking, and checked again once open: a FIFO put in the file's
        # place after the stat must not block either.
        fd = os.open(path, os.O_RDONLY | getattr(os, "O_NONBLOCK", 0))
        with open(fd, "rb") as f:
            if not stat.S_ISREG(os.fstat(fd).st_mode):
                raise MapError(f"{path!r} is not a regular file, not a map file")
            data = f.read(MAX_MAP_BYTES + 1)
    except OSError as e:
        raise MapError(f"map file {path!r} cannot be read ({e.strerror or e})") from None
    if len(data) > MAX_MAP_BYTES:
        raise MapError(f"map file {path!r} is more than the {MAX_MAP_BYTES} bytes a map may take")
    try:
        # utf-8-sig: a byte-order mark, as some editors write, is not a map character.
        text = data.decode("utf-8-sig")
    except UnicodeDecodeError as e:
        raise MapError(f"{path!r} is not a text map file (not UTF-8 at byte {e.start})") from None
    return room_from_map(text, name=os.path.splitext(os.path.basename(path))[0])


def parse_generated(spec: str) -> list[int]:
    """Seeds of ``"generated:<items>"``: comma-separated seeds ``N`` and
    inclusive ranges ``A-B``, each seed ``0`` to ``MAX_SEED``.  Raises
    ``MapError``."""
    if not spec.startswith(GENERATED_PREFIX):
        raise MapError(f"not a generated room set: {spec!r}")
    spans = [_span_of(item.strip(), spec) for item in spec[len(GENERATED_PREFIX) :].split(",")]
    # Counted before any list is built: 'generated:0-4000000000' is refused at once.
    if sum(b - a + 1 for a, b in spans) > MAX_GENERATED:
        raise MapError(f"{spec!r} names more than {MAX_GENERATED} generated rooms (each costs a follower check)")
    return [s for a, b in spans for s in range(a, b + 1)]


_SEED = re.compile(r"0|[1-9][0-9]*")


def _span_of(item: str, spec: str) -> tuple[int, int]:
    """The inclusive seed range ``(A, B)`` of one item ``N`` or ``A-B`` of a
    generated set ``spec``."""
    parts = item.split("-")
    if len(parts) > 2 or not all(_SEED.fullmatch(p) for p in parts):
        raise MapError(
            f"bad generated room spec {spec!r}: expected 'generated:N', 'generated:A-B' (A <= B) "
            "or a comma-separated list of those, seeds decimal digits without leading zeros, 0 to "
            f"{MAX_SEED}"
        )
    a, b = int(parts[0]), int(parts[-1])
    if b > MAX_SEED:
        raise MapError(f"generated room seed {b} in {spec!r} is out of range: seeds are 0 to {MAX_SEED}")
    if b < a:
        raise MapError(f"bad generated room spec {spec!r}: the range {item!r} runs backwards (A-B needs A <= B)")
    return a, b
