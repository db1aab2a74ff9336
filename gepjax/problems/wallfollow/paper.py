"""The reference counts of "Evolving Robotic Neuro-Controllers Using Gene
Expression Programming": Table IV's successes, which the fidelity study
compares against."""

from __future__ import annotations

# Table IV: successes of PAPER_RUNS runs per activation and room.
PAPER_RUNS = 20
PAPER_SUCCESSES = {("ramp", "env1"): 10, ("ramp", "env2"): 9, ("linear", "env1"): 4, ("linear", "env2"): 7}

__all__ = ["PAPER_RUNS", "PAPER_SUCCESSES"]
