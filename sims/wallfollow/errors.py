"""The simulator's error types: every mistake in a map, a room name or a
simulator parameter is a ``SimError``.

A caller that builds rooms and parameters from its own input (a config, a
command line) catches ``SimError`` alone and re-raises it in its own
vocabulary; ``field`` names what was wrong as data, so it need not parse the
message.  ``str(e)`` is the message, one line.
"""

from __future__ import annotations


class SimError(ValueError):
    """Base class of the simulator's input errors.

    Args:
        field: what was wrong (a parameter name), or ``None`` where the
            message names it (a map's row and column, a room's name).
        message: what is allowed, in one line.  With one argument, that
            argument is the message and ``field`` is ``None``.
    """

    def __init__(self, field: str | None, message: str | None = None):
        if message is None:  # one-argument form: the whole message
            field, message = None, field
        self.field = field
        self.message = message
        super().__init__(message)


class MapError(SimError):
    """A room map is malformed, or a room name names no room; the message
    names the row and column, or the name."""


class SimParamsError(SimError):
    """A simulator parameter has an unknown name or an invalid value;
    ``field`` names it (``None`` for an unknown name)."""
