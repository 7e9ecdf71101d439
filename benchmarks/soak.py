"""A soak of the live loop: a replay source and a recording at 1 kHz for minutes on end.

    python benchmarks/soak.py [--minutes 10] [--rate 1000] [--slave sdh8] [--method subspace]
        [--realtime PRIO] [--output benchmarks/results/soak.json] [--keep DIR]

The session ``retarget teleop --to sdh8 [--method M] --source replay:DEMO --record run.csv --rate 1000``
builds, with the bundled demo recording replayed in a loop at one frame per tick (every tick
maps a new frame), for ``--minutes``. Per minute: ticks and achieved rate [Hz], overruns,
latency (frame -> command) p50, p99 and max [ms], compute per tick p99 and max [ms], and the
process's RSS [MB]; for the run: the loop's own statistics, RSS at the start and the end,
and the recording read back (rows must equal ticks). Printed and written as JSON (default
``benchmarks/results/soak.json``); the recording goes to a temporary folder and is deleted
unless ``--keep DIR``. ``--realtime PRIO`` runs the loop with SCHED_FIFO at that priority
(``retarget teleop --realtime``; needs root or CAP_SYS_NICE), which keeps the rate on a
machine busy with other work.
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

from retarget.bench.machine import describe_machine
from retarget.io.bundled import demo_recording_path
from retarget.io.recording import read_recording
from retarget.model.registry import load_hand
from retarget.teleop.loop import TeleopLoop
from retarget.teleop.session import SessionOptions, build_session
from retarget.teleop.sinks import Command, Sink
from retarget.teleop.sources import ReplaySource

RESULTS = Path(__file__).resolve().parent / "results"
MINUTE_S = 60.0


def rss_mb() -> float:
    """This process's resident memory [MB] (Linux)."""
    for line in Path("/proc/self/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) / 1024
    return float("nan")


def _ms(values: list[float], q: float) -> float | None:
    return round(float(np.percentile(values, q)) * 1e3, 4) if values else None


class Minutes(Sink):
    """Per-minute figures of the loop it is a sink of: at each command it takes the tick's
    latency and the previous tick's compute time from the loop's statistics (the newest
    sample, when one was added), and closes a minute every :data:`MINUTE_S` of loop time."""

    def __init__(self, loop: TeleopLoop) -> None:
        self.loop = loop
        self.rows: list[dict[str, Any]] = []
        self.last_t: float | None = None
        self._reset(None)

    def _reset(self, t: float | None) -> None:
        stats = self.loop.stats
        self.start_t = t
        self.ticks = 0
        self.latency: list[float] = []
        self.compute: list[float] = []
        self._latency_n = stats.latency.count
        self._compute_n = stats.compute.count
        self._overruns = stats.overruns

    def send(self, command: Command) -> None:
        stats = self.loop.stats
        if self.start_t is None:
            self.start_t = command.t
        self.last_t = command.t
        self.ticks += 1
        if stats.latency.count != self._latency_n:
            self._latency_n = stats.latency.count
            self.latency.append(stats.latency.recent[-1])
        if stats.compute.count != self._compute_n:
            self._compute_n = stats.compute.count
            self.compute.append(stats.compute.recent[-1])
        if command.t - self.start_t >= MINUTE_S:
            self.close_minute(command.t)

    def close_minute(self, t: float) -> None:
        """Record the minute that ends at loop time ``t`` [s]."""
        if not self.ticks or self.start_t is None:
            return
        span = max(t - self.start_t, 1e-9)
        self.rows.append(
            {
                "minute": len(self.rows) + 1,
                "seconds": round(span, 3),
                "ticks": self.ticks,
                "rate_hz": round(self.ticks / span, 2),
                "overruns": self.loop.stats.overruns - self._overruns,
                "latency_p50_ms": _ms(self.latency, 50),
                "latency_p99_ms": _ms(self.latency, 99),
                "latency_max_ms": round(max(self.latency) * 1e3, 4) if self.latency else None,
                "compute_p99_ms": _ms(self.compute, 99),
                "compute_max_ms": round(max(self.compute) * 1e3, 4) if self.compute else None,
                "rss_mb": round(rss_mb(), 1),
            }
        )
        print(
            "minute {minute}: {rate_hz} Hz, overruns {overruns}, latency p99 {latency_p99_ms} "
            "max {latency_max_ms} ms, compute p99 {compute_p99_ms} ms, RSS {rss_mb} MB".format(
                **self.rows[-1]
            ),
            flush=True,
        )
        self._reset(t)

    def close(self, stats: dict[str, Any] | None = None) -> None:
        if self.last_t is not None and self.ticks > 0.5 * MINUTE_S * self.loop.rate:
            self.close_minute(self.last_t)  # a last part of a minute, if it is most of one


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--minutes", type=float, default=10.0, help="length of the soak [min]")
    parser.add_argument("--rate", type=float, default=1000.0, help="loop rate [Hz]")
    parser.add_argument("--slave", default="sdh8", help="the slave hand (master: human)")
    parser.add_argument("--method", default="subspace", help="the mapping method")
    parser.add_argument("--output", type=Path, default=RESULTS / "soak.json")
    parser.add_argument("--keep", type=Path, default=None, help="keep the recording in DIR")
    parser.add_argument("--realtime", type=int, default=None, metavar="PRIO", help="SCHED_FIFO")
    args = parser.parse_args(argv)
    started = time.time()
    folder = Path(tempfile.mkdtemp(prefix="retarget-soak-")) if args.keep is None else args.keep
    folder.mkdir(parents=True, exist_ok=True)
    record = folder / "soak.csv"
    human = load_hand("human")
    recording = read_recording(demo_recording_path())
    source = ReplaySource(recording, human, speed=0, loop=True)
    options = SessionOptions(
        slave=args.slave,
        method=args.method,
        rate=args.rate,
        duration=args.minutes * MINUTE_S,
        record=record,
        realtime=args.realtime,
    )
    session = build_session(options, source=source)
    minutes = Minutes(session.loop)
    session.add_sink(minutes)
    rss_start = rss_mb()
    stats = session.run(handle_signals=True)
    rss_end = rss_mb()
    written = read_recording(record)
    size_mb = record.stat().st_size / 1e6
    summary = stats.to_json()
    result = {
        "command": "python benchmarks/soak.py " + " ".join(sys.argv[1:]),
        "machine": describe_machine(),
        "settings": {
            "minutes": args.minutes,
            "rate_hz": args.rate,
            "master": "human",
            "slave": args.slave,
            "method": args.method,
            "source": f"replay:{demo_recording_path().name} (loop, one frame per tick, "
            f"{len(recording.q)} frames)",
            "record": "csv",
            "realtime_priority": args.realtime,
        },
        "per_minute": minutes.rows,
        "run": {
            "achieved_rate_hz": summary["achieved_rate_hz"],
            "steps": stats.steps,
            "elapsed_s": summary["elapsed_s"],
            "overruns": stats.overruns,
            "latency_p50_ms": summary["latency_p50_ms"],
            "latency_p99_ms": summary["latency_p99_ms"],
            "latency_max_ms": summary["latency_max_ms"],
            "compute_p50_ms": summary["compute_p50_ms"],
            "compute_p99_ms": summary["compute_p99_ms"],
            "frames": stats.frames,
            "rejected_total": stats.rejected_total,
            "states": summary["states"],
            "stopped_by": stats.stopped_by,
            "warnings": stats.warnings,
        },
        "rss_mb_start": round(rss_start, 1),
        "rss_mb_end": round(rss_end, 1),
        "recording": {
            "rows": len(written.q),
            "rows_equal_ticks": len(written.q) == stats.steps,
            "size_mb": round(size_mb, 1),
        },
        "elapsed_s": round(time.time() - started, 1),
    }
    if args.keep is None:
        for path in folder.iterdir():
            path.unlink()
        folder.rmdir()
    args.output.parent.mkdir(parents=True, exist_ok=True)
    args.output.write_text(json.dumps(result, indent=1) + "\n", encoding="utf-8")
    run = result["run"]
    print(
        f"soak {args.minutes:g} min at {args.rate:g} Hz: {run['achieved_rate_hz']} Hz, "
        f"{stats.overruns} overruns, latency p99 {run['latency_p99_ms']} ms, max "
        f"{run['latency_max_ms']} ms; RSS {rss_start:.1f} -> {rss_end:.1f} MB; recording "
        f"{len(written.q)} rows ({size_mb:.1f} MB), rows == ticks: {len(written.q) == stats.steps}"
    )
    print(f"wrote {args.output}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
