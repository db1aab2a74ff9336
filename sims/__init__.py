"""Simulators that serve as gepjax tasks (docs/design.md); ``sims.wallfollow``
is the wall-following robot of the paper's section IV.  Imports nothing from the
engine."""
