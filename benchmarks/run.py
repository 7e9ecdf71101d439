"""Run every benchmark and write benchmarks/results/bench.md and bench.json.

Same as ``retarget bench`` (which also drops OPENBLAS_CORETYPE / OPENBLAS_L2_SIZE for its own
run); this script is for a checkout:

    python benchmarks/run.py [--quick] [--skip-peers] [--output-dir DIR]
"""

from __future__ import annotations

import sys
from pathlib import Path

from retarget.cli.main import main

if __name__ == "__main__":
    args = sys.argv[1:]
    if "--output-dir" not in args:
        args += ["--output-dir", str(Path(__file__).parent / "results")]
    sys.exit(main(["bench", *args]))
