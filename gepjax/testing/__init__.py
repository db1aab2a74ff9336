"""Test helpers that ship with the package: the float64 reference evaluator
of Karva genes (:func:`reference_evaluate`) and the conformance check every
registered problem passes (:func:`check_task`)."""

from gepjax.testing.conformance import check_task
from gepjax.testing.reference import reference_evaluate

__all__ = ["check_task", "reference_evaluate"]
