"""The project's error types: every mistake a user can make is one of these.

A user error carries the name of what was wrong as data (``field``), so a
caller can map it to its own vocabulary (the config maps a genome-spec field
to its TOML key) without parsing the message text.  Anything else raised from
inside gepjax is a bug.
"""

from __future__ import annotations


class UserError(ValueError):
    """Base class of every error caused by the user's input (a config value,
    a gene string, a map file, a results folder).

    Args:
        field: what was wrong: a field, key, file, row or column.
        message: what is allowed, in one line.

    Examples:
        >>> e = UserError("head", "must be an integer >= 1, got 0")
        >>> str(e), e.field
        ('head: must be an integer >= 1, got 0', 'head')
    """

    def __init__(self, field: str, message: str | None = None):
        if message is None:  # one-argument form: the whole message
            field, message = "", field
        self.field = field
        self.message = message
        super().__init__(f"{field}: {message}" if field else message)


class SpecError(UserError):
    """A genome spec, activation, selection or evaluation parameter holds a
    value outside its allowed set; ``field`` names the parameter."""
