"""The built-in problems, one module (or package) each, registered here by
module path: a problem's module (and its simulator) is imported only when the
problem is first made (:func:`gepjax.make_problem`), so ``import gepjax`` and
the config import none of them.

Built in: ``wallfollow`` (the paper's robot, section IV), ``xor`` and
``multiplexer6`` (Ferreira's GEP-NN benchmarks, :mod:`.boolean`), ``symreg``
(symbolic regression, :mod:`.regression`), ``parity3`` (:mod:`.parity`).
A new problem is one new file in this folder (``parity.py`` is an example)
and one line in :data:`BUILTIN`; a problem outside gepjax calls
:func:`gepjax.register_problem` itself.
"""

from __future__ import annotations

from gepjax.task import register_problem

# name -> (problem factory, its extra config fields or ()), as module paths.
BUILTIN = {
    "wallfollow": ("gepjax.problems.wallfollow:WallFollow", "gepjax.problems.wallfollow.fields:FIELDS"),
    "xor": ("gepjax.problems.boolean:Xor", ()),
    "multiplexer6": ("gepjax.problems.boolean:Multiplexer6", ()),
    "symreg": ("gepjax.problems.regression:SymbolicRegression", ()),
    "parity3": ("gepjax.problems.parity:Parity3", ()),
}

for _name, (_factory, _fields) in BUILTIN.items():
    register_problem(_name, _factory, fields=_fields, _builtin=True)
