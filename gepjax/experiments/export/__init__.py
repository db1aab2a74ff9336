"""Evolved controllers as files: a JSON document, a standalone NumPy module
and a dependency-free C99 function, all evaluating the same network.

``gepjax export RESULTS_DIR [--variant LABEL] [--room NAME] [--run K]
[--format json|python|c] [-o FILE]`` writes the best chromosome of one run
of a results folder (default: the run with the highest best fitness over
its room's maximum, ties to the first in (variant, room, run) order).

Modules: :mod:`.format` (the document's format and its check),
:mod:`.evaluator` (the NumPy evaluator, :class:`Controller` and
:func:`load_controller`), :mod:`.document` (building a document from a
chromosome or a results folder, :func:`write`), :mod:`.pysource` (the Python
writer), :mod:`.csource` (the C writer), :mod:`.command` (the command line).

Examples:
    >>> import numpy as np
    >>> ctrl = Controller(example_document())
    >>> [round(float(v), 3) for v in ctrl(np.full(8, 0.5))]
    [0.5, -0.7]
"""

from __future__ import annotations

from gepjax.experiments.results import ResultsFolder

from .command import add_cli
from .csource import to_c
from .document import controller_document, example_document, export_document, networks, run_document, write
from .evaluator import Controller, check_test_vectors, load_controller, run_network, spec_of
from .format import FORMAT, FORMAT_VERSION, FORMATS, SUFFIX, check_document
from .pysource import to_python

__all__ = [
    "Controller",
    "FORMAT",
    "FORMATS",
    "FORMAT_VERSION",
    "ResultsFolder",
    "SUFFIX",
    "add_cli",
    "check_document",
    "check_test_vectors",
    "controller_document",
    "example_document",
    "export_document",
    "load_controller",
    "networks",
    "run_document",
    "run_network",
    "spec_of",
    "to_c",
    "to_python",
    "write",
]
