"""The results of a sweep and their folder: :class:`SweepResult` (plain
numpy arrays indexed ``(variant, room, run, generation)``, no JAX, so
reports read a folder without compiling anything; a toy task has one
"room", e.g. ``["xor"]``) in :mod:`.record`, and the one reader of results
folders in :mod:`.reader`.

Results folder (every file written by :meth:`SweepResult.save`):

- ``config.toml``: the resolved config (``Config.to_toml()``), verbatim.
- ``history.csv``: columns ``variant, room, run, generation, best_fitness,
  mean_fitness``, one row per (variant, room, run, generation), in that
  nesting order; ``generation`` counts from 0 (the initial population).
- ``summary.json``: ``variants``, ``rooms``, ``max_fitness`` (room ->
  Table I maximum), ``runs``, ``generations`` and ``results``: variant ->
  room -> ``success_rate``, ``success_percent``, ``successes``,
  ``final_best_mean``, ``final_best_std`` (``ddof=1``; ``null`` for one
  run), ``final_mean_mean``, ``first_success`` (per run, -1 = never).
- ``success.md`` / ``success.csv``: Table IV's layout, rows rooms, columns
  variants, % of runs that reached the room's maximum (one decimal).
- ``best_chromosomes.json``: ``{"variants", "rooms", "runs": [{"variant",
  "room", "run", "best_fitness", "karva", "expression"}, ...]}``;
  ``best_chromosomes.md``: the same for reading.
- ``run.json``: ``meta``, the facts of this particular run (wall and
  compile times, date, machine, devices, processes, ``resumed_from``).
- ``manifest.json``: the SHA-256 of every file above but ``run.json`` (and
  of the ``best_<variant>.npz``), written last (:mod:`.manifest`).

Every file but ``run.json`` depends on the config alone, so two runs of the
same command write byte-identical files.  A save replaces them as one unit
(written beside, then moved in, the manifest last), so a crash or a full
disk leaves the old results or the new ones.  A folder older than ``run.json``
keeps ``meta`` in ``summary.json``; the reader takes either.
"""

from .reader import ResultsFolder, ResultsFolderError, check_results_folder, read_results
from .record import HISTORY_COLUMNS, TABLE_I_MAX, SweepResult, run_best, success_from_history

__all__ = [
    "HISTORY_COLUMNS",
    "TABLE_I_MAX",
    "ResultsFolder",
    "ResultsFolderError",
    "SweepResult",
    "check_results_folder",
    "read_results",
    "run_best",
    "success_from_history",
]
