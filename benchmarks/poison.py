"""The live loop under a flood of poison messages (issue 13's done-when, the long run).

    python benchmarks/poison.py [--seconds 30] [--rate 1000] [--valid-rate 1000]
        [--poison-rate 1000] [--realtime PRIO] [--output benchmarks/results/poison.json]

A publisher process (this script with ``--serve``) sends valid glove frames of the ``human``
hand at ``--valid-rate`` [Hz] and, in the second run, ``--poison-rate`` poison messages per
second among them, drawn (seeded) from the corpus below: the issue's huge integers, 5000-digit
numbers and deep nesting, NaN and overflowing floats, out-of-range values, messages over the
64 KiB limit, bad UTF-8, not JSON, wrong names, lengths and types, and once a second a
message over ZeroMQ's 1 MiB hard cap. Each run is the session ``retarget teleop --to sdh8
--source zmq://127.0.0.1:PORT --rate RATE`` builds, for ``--seconds``: first without poison
(the baseline), then with it. Printed and written as JSON: the achieved rate against the
target and the baseline, latency (frame stamp -> command) and compute per tick, the watchdog
states, the longest stretch out of the live state and the longest gap between good frames
(both after the first good frame), the poison counted by reason, reconnects, and RSS.
Done when: the poisoned run keeps >= 95 % of its rate and never leaves the live state for as
long as the watchdog's ``stale_after``. ``--realtime PRIO`` runs the loop with SCHED_FIFO
(``retarget teleop --realtime``; root or CAP_SYS_NICE), for a machine busy with other work.
"""

from __future__ import annotations

import argparse
import json
import random
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np
import zmq

import retarget
from retarget.bench.machine import describe_machine
from retarget.teleop.session import SessionOptions, build_session
from retarget.teleop.sinks import Command, Sink

RESULTS = Path(__file__).resolve().parent / "results"
SEED = 13


def poison_corpus(names: list[str], values: list[float]) -> dict[str, bytes]:
    """The poison messages by kind [bytes]; each is refused by the parser or the source."""
    n = len(names)
    head = '{"stamp": 1765600000.0, "names": ' + json.dumps(names) + ', "values": '

    def msg(values_text: str, extra: str = "") -> bytes:
        return (head + values_text + extra + "}").encode()

    return {
        "huge_int": msg("[1" + "0" * 400 + "]"),
        "5000_digits": msg("[" + "1" * 5000 + "]"),
        "deep_lists": b"[" * 1000,
        "deep_objects": b'{"a":' * 1000,
        "deep_field": msg(json.dumps(values), ', "x": ' + "[" * 40 + "]" * 40),
        "nan": msg(json.dumps([float("nan")] * n)),
        "float_overflow": msg("[" + ",".join(["1e400"] * n) + "]"),
        "out_of_range": msg("[" + ",".join(["1e13"] * n) + "]"),
        "huge_stamp": msg(json.dumps(values)).replace(b"1765600000.0", b"9" * 4400),
        "oversized": b"{" + b" " * 70_000 + b"}",
        "not_json": b"not json {",
        "bad_utf8": b"\xff\xfe\xfd",
        "empty": b"",
        "not_an_object": b"[1, 2, 3]",
        "wrong_names": json.dumps(
            {"stamp": 1.0, "names": [*names[:-1], "elbow"], "values": values}
        ).encode(),
        "wrong_length": json.dumps({"stamp": 1.0, "names": names, "values": values[:-1]}).encode(),
        "bool_stamp": json.dumps({"stamp": True, "names": names, "values": values}).encode(),
        "string_values": json.dumps({"stamp": 1.0, "names": names, "values": ["0.1"] * n}).encode(),
        "number_names": json.dumps(
            {"stamp": 1.0, "names": list(range(n)), "values": values}
        ).encode(),
        "zero_quaternion": json.dumps(
            {
                "stamp": 1.0,
                "names": names,
                "values": values,
                "wrist": {"position": [0, 0, 0], "quaternion": [0, 0, 0, 0]},
            }
        ).encode(),
    }


def serve(
    names: list[str], values: list[float], seconds: float, valid_hz: float, poison_hz: float
) -> None:
    """The publisher process: bind 127.0.0.1, print the endpoint, send for ``seconds``, then
    print what was sent (JSON) and exit."""
    corpus = poison_corpus(names, values)
    kinds = sorted(corpus)
    rng = random.Random(SEED)
    socket = zmq.Context.instance().socket(zmq.PUB)
    socket.setsockopt(zmq.LINGER, 0)
    socket.setsockopt(zmq.SNDHWM, 1_000_000)
    socket.bind("tcp://127.0.0.1:*")
    print(socket.getsockopt(zmq.LAST_ENDPOINT).decode(), flush=True)
    sent: dict[str, int] = {"valid": 0, "over_hard_cap": 0}
    start = time.monotonic()
    next_valid = next_poison = start
    next_huge = start + 1.0
    while time.monotonic() - start < seconds:
        now = time.monotonic()
        while now >= next_valid:
            socket.send(
                json.dumps({"stamp": time.time(), "names": names, "values": values}).encode()
            )
            sent["valid"] += 1
            next_valid += 1.0 / valid_hz
        while poison_hz > 0 and now >= next_poison:
            kind = rng.choice(kinds)
            socket.send(corpus[kind])
            sent[kind] = sent.get(kind, 0) + 1
            next_poison += 1.0 / poison_hz
        if poison_hz > 0 and now >= next_huge:
            socket.send(b"x" * (2 << 20))
            sent["over_hard_cap"] += 1
            next_huge += 1.0
        time.sleep(0.0002)
    sent["seconds"] = round(time.monotonic() - start, 3)  # type: ignore[assignment]
    print(json.dumps(sent), flush=True)


class Watch(Sink):
    """Keeps, per tick, the loop time [s] of each command that came from a new frame, and the
    stretches spent out of the live state after the first live tick."""

    def __init__(self) -> None:
        self.fresh: list[float] = []
        self.last_master: object = None
        self.live_seen = False
        self.out_since: float | None = None
        self.longest_out = 0.0
        self.ticks: dict[str, int] = {}

    def send(self, command: Command) -> None:
        self.ticks[command.state] = self.ticks.get(command.state, 0) + 1
        if command.q_master is not None and command.q_master is not self.last_master:
            self.fresh.append(command.t)
            self.last_master = command.q_master
        if command.state == "live":
            self.live_seen = True
            if self.out_since is not None:
                self.longest_out = max(self.longest_out, command.t - self.out_since)
                self.out_since = None
        elif self.live_seen and self.out_since is None:
            self.out_since = command.t

    def close(self, stats: dict[str, Any] | None = None) -> None:
        pass


def rss_mb() -> float:
    """This process's resident memory [MB] (Linux)."""
    for line in Path("/proc/self/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) / 1024
    return float("nan")


def one_run(args: argparse.Namespace, poison_hz: float) -> dict[str, Any]:
    """One session fed by a fresh publisher; its figures."""
    human = retarget.load_hand("human")
    values = np.clip(np.asarray(human.origin) + 0.2, human.lower, human.upper).tolist()
    command = [
        sys.executable,
        __file__,
        "--serve",
        json.dumps(list(human.joint_names)),
        json.dumps(values),
    ]
    command += [str(args.seconds + 3.0), str(args.valid_rate), str(poison_hz)]
    publisher = subprocess.Popen(command, stdout=subprocess.PIPE, text=True)
    watch = Watch()
    try:
        assert publisher.stdout is not None
        endpoint = publisher.stdout.readline().strip()
        options = SessionOptions(
            slave="sdh8",
            source=f"zmq://{endpoint.removeprefix('tcp://')}",
            rate=args.rate,
            duration=args.seconds,
            realtime=args.realtime,
        )
        session = build_session(options, [watch])
        rss_before = rss_mb()
        stats = session.run(handle_signals=False)
        rss_after = rss_mb()
        out, _ = publisher.communicate(timeout=60)
    finally:
        if publisher.poll() is None:
            publisher.kill()
            publisher.communicate()
    sent = json.loads(out.strip().splitlines()[-1])
    summary = stats.to_json()
    counters = stats.source
    gaps = np.diff(watch.fresh) if len(watch.fresh) > 1 else np.array([np.inf])
    return {
        "poison_per_s": poison_hz,
        "target_rate_hz": args.rate,
        "achieved_rate_hz": summary["achieved_rate_hz"],
        "rate_fraction_of_target": round(stats.achieved_rate / args.rate, 4),
        "overruns": stats.overruns,
        "latency_p50_ms": summary["latency_p50_ms"],
        "latency_p99_ms": summary["latency_p99_ms"],
        "latency_max_ms": summary["latency_max_ms"],
        "compute_p50_ms": summary["compute_p50_ms"],
        "compute_p99_ms": summary["compute_p99_ms"],
        "compute_max_ms": round(stats.compute.max * 1e3, 3),
        "steps": stats.steps,
        "frames": stats.frames,
        "dropped": stats.dropped,
        "states": summary["states"],
        "longest_out_of_live_s": round(watch.longest_out, 4),
        "longest_gap_between_good_frames_s": round(float(gaps.max()), 4),
        "stale_after_s": options.safety.stale_after,
        "malformed": {
            k.removeprefix("malformed_"): v
            for k, v in counters.items()
            if k.startswith("malformed_") and v
        },
        "malformed_total": counters.get("malformed", 0),
        "reconnects": counters.get("reconnects", 0),
        "source_errors": stats.source_errors,
        "rss_mb_before_after": [round(rss_before, 1), round(rss_after, 1)],
        "publisher_sent": sent,
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--seconds", type=float, default=30.0, help="length of each run [s]")
    parser.add_argument("--rate", type=float, default=1000.0, help="loop rate [Hz]")
    parser.add_argument("--valid-rate", type=float, default=1000.0, help="glove frames [Hz]")
    parser.add_argument("--poison-rate", type=float, default=1000.0, help="poison messages per s")
    parser.add_argument("--realtime", type=int, default=None, metavar="PRIO", help="SCHED_FIFO")
    parser.add_argument("--output", type=Path, default=RESULTS / "poison.json")
    parser.add_argument("--serve", nargs=5, metavar="ARG", help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.serve:
        names, values, seconds, valid_hz, poison_hz = args.serve
        serve(
            json.loads(names), json.loads(values), float(seconds), float(valid_hz), float(poison_hz)
        )
        return 0
    started = time.time()
    baseline = one_run(args, 0.0)
    poisoned = one_run(args, args.poison_rate)
    ratio = poisoned["achieved_rate_hz"] / baseline["achieved_rate_hz"]
    done = {
        "rate_kept_at_least_95_percent": poisoned["rate_fraction_of_target"] >= 0.95,
        "never_out_of_live_for_stale_after": poisoned["longest_out_of_live_s"]
        < poisoned["stale_after_s"],
        "poisoned_over_baseline_rate": round(ratio, 4),
    }
    result = {
        "command": "python benchmarks/poison.py " + " ".join(sys.argv[1:]),
        "machine": describe_machine(),
        "settings": {
            "seconds": args.seconds,
            "rate_hz": args.rate,
            "valid_rate_hz": args.valid_rate,
            "poison_per_s": args.poison_rate,
            "realtime_priority": args.realtime,
            "seed": SEED,
        },
        "baseline": baseline,
        "poisoned": poisoned,
        "done_when": done,
        "elapsed_s": round(time.time() - started, 1),
    }
    args.output.parent.mkdir(parents=True, exist_ok=True)
    args.output.write_text(json.dumps(result, indent=1) + "\n", encoding="utf-8")
    for name in ("baseline", "poisoned"):
        run = result[name]
        print(
            f"{name:9s}: {run['achieved_rate_hz']:.1f} Hz of {run['target_rate_hz']:g} "
            f"({100 * run['rate_fraction_of_target']:.1f} %), latency p50 {run['latency_p50_ms']} "
            f"p99 {run['latency_p99_ms']} max {run['latency_max_ms']} ms, compute p99 "
            f"{run['compute_p99_ms']} ms, out of live at most {run['longest_out_of_live_s']} s, "
            f"longest gap {run['longest_gap_between_good_frames_s']} s, malformed "
            f"{run['malformed_total']}, reconnects {run['reconnects']}, states {run['states']}"
        )
    print(f"poisoned / baseline rate: {ratio:.4f}; done when: {done}")
    print(f"wrote {args.output}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
