"""Only the side-by-side rows (dex-retargeting, dexi-rs, our fingertip and subspace mappings on
the Allegro hand), printed as a Markdown table: ``python benchmarks/peers.py [--quick]``."""

from __future__ import annotations

import sys

from retarget.bench.peers import peer_rows
from retarget.bench.report import table
from retarget.bench.run import Settings, _inputs_for_peers


def main(quick: bool) -> None:
    """Measure and print."""
    s = Settings.for_mode(quick)
    inputs, notes = _inputs_for_peers(s.peer_stride)
    rows, config = peer_rows(inputs, s.peer_repeats)
    header = ["input", "method", "median us", "p99 us", "error mean mm", "status"]
    print(
        table(
            header,
            [[r.input, r.method, r.median_us, r.p99_us, r.error_mean_mm, r.status] for r in rows],
        )
    )
    for note in [*notes, f"config: {config}"]:
        print(f"- {note}")


if __name__ == "__main__":
    main("--quick" in sys.argv[1:])
