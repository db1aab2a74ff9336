"""``gepjax export``: the best chromosome of one run of a results folder,
written as a controller file."""

from __future__ import annotations

import os
import pathlib

from gepjax.errors import UserError
from gepjax.experiments.safeio import check_output_file

from .document import SELECTION_RULE, export_document, write
from .format import FORMATS, SUFFIX


def _cmd_export(args) -> int:
    from gepjax.experiments import status

    fmt = args.format
    if args.output is not None and not args.output.strip():
        raise UserError("--output", "is empty; give a file name, or leave -o out for its default")
    if args.output is not None and os.path.lexists(args.output):  # before the folder is read
        check_output_file(args.output, "--output")
    with status.waiting(
        f"reading {args.results_dir} and checking the controller against its test vectors ...",
        repeat="reading and checking the controller ...",
        delay=1.0,
    ):
        doc = export_document(args.results_dir, args.variant, args.room, args.run)
    if args.output is not None:
        path = pathlib.Path(args.output)
    else:
        from gepjax.experiments.names import safe_name

        p = doc["provenance"]
        stem = f"controller_{safe_name(p['variant'])}_{safe_name(p['room'])}_run{p['run']}"
        path = pathlib.Path(args.results_dir) / (stem + SUFFIX[fmt])
    for written in write(doc, path, fmt):
        print(written)
    p = doc["provenance"]
    print(
        f"{p['variant']} / {p['room']} / run {p['run']}: fitness {p['fitness']:g} of {p['max_fitness']:g}, "
        f"first reached in generation {p['first_best_generation']}"
    )
    return 0


def add_cli(subparsers) -> None:
    """Add ``gepjax export`` to the command line."""
    p = subparsers.add_parser(
        "export",
        help="write an evolved controller as JSON, standalone Python or C",
        description="Write the best chromosome of one run as a controller. What --variant, "
        f"--room and --run leave open is chosen by {SELECTION_RULE} (recorded in "
        "the JSON's provenance.selection).",
    )
    p.add_argument("results_dir", help="a results folder written by `gepjax sweep`")
    p.add_argument(
        "--variant",
        "--best-of",
        default=None,
        metavar="VARIANT",
        help="the best run of this variant (default: the best run of every variant)",
    )
    p.add_argument("--room", default=None, help="training room (default: the best run's)")
    p.add_argument("--run", type=int, default=None, help="run index (default: the best run)")
    p.add_argument("--format", choices=FORMATS, default="json", help="json (default), python (NumPy only) or c (C99)")
    p.add_argument(
        "-o",
        "--output",
        default=None,
        help="output file (default RESULTS_DIR/controller_<variant>_<room>_run<K>.<ext>)",
    )
    p.set_defaults(
        fn=_cmd_export, cpu_devices=None, coordinator=None, num_processes=None, process_id=None, compile_cache=None
    )


__all__ = ["add_cli"]
