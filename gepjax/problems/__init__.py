"""The registered problems, one module (or package) each.

Every module here registers its problems with :func:`gepjax.register_task`
when it is imported; :func:`load_all` imports them all.  ``import gepjax``
imports none of them, so no simulator loads until a problem is used.  A new
problem is one new file in this folder: ``parity.py`` is an example.

Built in: ``wallfollow`` (the paper's robot, section IV), ``xor`` and
``multiplexer6`` (Ferreira's GEP-NN benchmarks, :mod:`.boolean`), ``symreg``
(symbolic regression, :mod:`.regression`), ``parity3`` (:mod:`.parity`),
``gymnax`` (any gymnax environment, :mod:`.gymnax`; the ``peers`` extra).
"""

from __future__ import annotations

import importlib
import pkgutil

_LOADED = False


def module_names() -> list[str]:
    """The problem modules of this package (found on disk, not imported)."""
    return sorted(m.name for m in pkgutil.iter_modules(__path__) if not m.name.startswith("_"))


def load_all() -> None:
    """Import every problem module, so that each registers its problems."""
    global _LOADED
    if _LOADED:
        return
    for name in module_names():
        importlib.import_module(f"{__name__}.{name}")
    _LOADED = True
