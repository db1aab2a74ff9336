"""Room names resolved to rooms: built-in maps, generated sets, map files and
folders.

A room selector is one of:

- a built-in name (``BUILTIN_ROOMS``: ``"env1"`` and ``"env2"``, the
  paper's Environments 1 and 2, Table I);
- a generated set ``"generated:<items>"``: comma-separated seeds ``N`` and
  inclusive ranges ``A-B`` (``"generated:0-7"``, ``"generated:0,4,9-11"``),
  rooms of ``generate.py`` named ``generated:<seed>``;
- a map file (the room is named by the file's stem);
- a folder: its ``*.txt`` map files, sorted by name.

This module sits above the map parser (``rooms.py``) and the generator
(``generate.py``), so that the parser knows neither names nor generation.
"""

from __future__ import annotations

import os
from importlib import resources
from typing import NamedTuple, Sequence

from .errors import MapError
from .generate import generated_rooms
from .rooms import Room, room_from_map

BUILTIN_ROOMS = ("env1", "env2")
GENERATED_PREFIX = "generated:"

# Rooms one generated set may name: each is drawn and checked by a rollout of
# the follower, so a set this large already takes minutes
# (``python -m sims.wallfollow.generate`` generates 200).
MAX_GENERATED = 10_000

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
    if os.path.isfile(name):
        return _map_file(name)
    raise MapError(f"unknown room {name!r}: not one of {BUILTIN_ROOMS}, not 'generated:N' and no such file")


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
    out = [nr for item in spec for nr in _selected(item)]
    return out if named else [nr.room for nr in out]


def _selected(item: Selector | Room) -> list[NamedRoom]:
    """The rooms of one selector, named as :class:`NamedRoom` says."""
    if isinstance(item, Room):
        return [NamedRoom(item.name, item)]
    name = str(item)
    if name.startswith(GENERATED_PREFIX):
        rooms = generated_rooms(parse_generated(name))
        if len(rooms) == 1:
            return [NamedRoom(name, rooms[0])]
        return [NamedRoom(r.name, r) for r in rooms]
    if name not in BUILTIN_ROOMS and os.path.isdir(name):
        files = sorted(f for f in os.listdir(name) if f.endswith(".txt") and os.path.isfile(os.path.join(name, f)))
        if not files:
            raise MapError(f"folder {name!r} holds no map files (*.txt)")
        return [NamedRoom(path, load_room(path)) for path in (os.path.join(name, f) for f in files)]
    return [NamedRoom(name, load_room(name))]


def _map_file(path: str) -> Room:
    with open(path, "rb") as f:
        data = f.read()
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as e:
        raise MapError(f"{path!r} is not a text map file (not UTF-8 at byte {e.start})") from None
    return room_from_map(text, name=os.path.splitext(os.path.basename(path))[0])


def parse_generated(spec: str) -> list[int]:
    """Seeds of ``"generated:<items>"``: comma-separated seeds ``N`` and
    inclusive ranges ``A-B``.  Raises ``MapError``."""
    if not spec.startswith(GENERATED_PREFIX):
        raise MapError(f"not a generated room set: {spec!r}")
    seeds = []
    for item in spec[len(GENERATED_PREFIX) :].split(","):
        seeds.extend(_seeds_of(item.strip(), spec))
        if len(seeds) > MAX_GENERATED:
            raise MapError(f"{spec!r} names more than {MAX_GENERATED} generated rooms (each costs a follower check)")
    return seeds


def _seeds_of(item: str, spec: str) -> list[int]:
    """The seeds of one item ``N`` or ``A-B`` of a generated set ``spec``."""
    try:
        if "-" in item:
            a, b = item.split("-")
            a, b = int(a), int(b)
            if a < 0 or b < a:
                raise ValueError
            return list(range(a, b + 1))
        a = int(item)
        if a < 0:
            raise ValueError
        return [a]
    except ValueError:
        raise MapError(
            f"bad generated room spec {spec!r}: expected 'generated:N', 'generated:A-B' (A <= B) "
            "or a comma-separated list of those, seeds >= 0"
        ) from None
