"""``python -m benchmarks.peers [--quick] [--out DIR] [--only NAME]``: every
peer comparison in one process (see ``benchmarks.peers``)."""

from __future__ import annotations

import sys

from benchmarks.peers import main

if __name__ == "__main__":
    sys.exit(main())
