"""Details behind two contact figures of the README (issue 15) and one of ``map --jobs``
(issue 17), each measured side by side with what it replaced, in one run.

    python benchmarks/contact_detail.py [--repeats 5] > benchmarks/results/contact_detail.md

* **Distance rows per detection** on the Allegro (``HandContacts.rows`` at 300 seeded joint
  configurations within the limits, margin 5 mm: the self-collision limit's detection): the
  compiled rows against the Python rows (``RETARGET_NO_COMPILED``'s code path), median
  microseconds per call, best of ``repeats`` interleaved rounds, and whether they are equal.
* **The post-step's largest jump** on the demo recording, human -> Allegro (the shipped
  descriptor), subspace / joint / geometric with ``avoid_collisions``: the largest joint step
  between frames over the mapping's own largest step, with the release limit (the default)
  and without it (``ContactPostStep(release=False)``).
* **Where a ``--jobs 2`` continuation joins**: the 10k-frame benchmark recording
  (:func:`retarget.bench.speed.long_recording`) mapped by the fingertip method on two
  processes with the chunk boundary at 17 places from 4,600 to 5,400; per place, the frames
  the first worker's continuation replaced (64: it joined after one piece), for the Allegro
  and the Dex3.
"""

from __future__ import annotations

import argparse
import time
from typing import Any

import numpy as np

import retarget
from retarget.bench.inputs import demo_recording
from retarget.bench.speed import long_recording
from retarget.mappings import parallel
from retarget.mappings.avoidance import ContactPostStep
from retarget.model.contact import HandContacts
from retarget.model.registry import load_hand


def _configurations(contacts: HandContacts, count: int, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    low, high = contacts.model.jnt_range[:, 0], contacts.model.jnt_range[:, 1]
    return low + rng.random((count, contacts.model.nq)) * (high - low)


def detection_rows(repeats: int) -> list[str]:
    """Compiled against Python distance rows per detection on the Allegro."""
    contacts = HandContacts(load_hand("allegro"), margin=0.005)
    contacts.prepare_rows()
    configurations = _configurations(contacts, 300, seed=4)

    def compiled() -> tuple[float, list[Any]]:
        out, times = [], []
        for qpos in configurations:
            contacts.update_qpos(qpos, jacobians=True)
            start = time.perf_counter()
            out.append(contacts.rows())
            times.append(time.perf_counter() - start)
        return float(np.median(times)) * 1e6, out

    def python() -> tuple[float, list[Any]]:
        out, times = [], []
        for qpos in configurations:
            contacts.update_qpos(qpos, jacobians=True)
            start = time.perf_counter()
            out.append(contacts.rows(contacts.contacts(closest=True)))
            times.append(time.perf_counter() - start)
        return float(np.median(times)) * 1e6, out

    best = {"compiled": np.inf, "python": np.inf}
    results: dict[str, list[Any]] = {}
    for _ in range(repeats):
        for name, run in (("compiled", compiled), ("python", python)):
            us, rows = run()
            best[name] = min(best[name], us)
            results[name] = rows
    equal = all(
        np.array_equal(a[0], b[0]) and np.array_equal(a[1], b[1])
        for a, b in zip(results["compiled"], results["python"])
    )
    return [
        "## Distance rows per detection, Allegro, 300 configurations [us, median]\n",
        "| compiled | Python | ratio | bit for bit |",
        "|---|---|---|---|",
        f"| {best['compiled']:.1f} | {best['python']:.1f} | "
        f"{best['python'] / best['compiled']:.2f}x | {'yes' if equal else '**no**'} |",
        "",
        "Both times include MuJoCo's `mj_collision`; the forward kinematics before it "
        "(`update_qpos` with Jacobians, the same in both) is not in them.",
    ]


def jump_rows() -> list[str]:
    """The post-step's largest jump with and without the release limit."""
    human = load_hand("human")
    q = demo_recording().for_hand(human)
    lines = [
        "\n## Post-step's largest jump over the mapping's own, demo, human -> Allegro\n",
        "| method | mapping's largest step [rad] | with the release limit | without |",
        "|---|---|---|---|",
    ]
    for method in ("subspace", "joint", "geometric"):
        mapped = retarget.mapping("human", "allegro", method).map(q).q
        own = float(np.abs(np.diff(mapped, axis=0)).max())
        ratios = []
        for release in (True, False):
            post = ContactPostStep(load_hand("allegro"), human, avoid=True, release=release)
            out = post.apply_many(mapped)
            ratios.append(float(np.abs(np.diff(out, axis=0)).max()) / own)
        lines.append(f"| {method} | {own:.3f} | {ratios[0]:.2f}x | {ratios[1]:.2f}x |")
    return lines


def _boundary_at(b: int) -> Any:
    """A stand-in for :func:`retarget.mappings.parallel.chunk_bounds`: two chunks split at
    frame ``b``."""

    def bounds(
        frames: int, workers: int, continues: bool, warmup: int = parallel.WARMUP_FRAMES
    ) -> tuple[int, ...]:
        return (0, b, frames)

    return bounds


def join_rows() -> list[str]:
    """Frames a --jobs 2 continuation replaced, per chunk boundary."""
    q = long_recording(10_000)
    places = list(range(4600, 5401, 50))
    lines = [
        "\n## Frames a `--jobs 2` continuation replaced, by chunk boundary (10k frames)\n",
        "| slave | " + " | ".join(str(b) for b in places) + " | joined after one piece |",
        "|---|" + "---|" * len(places) + "---|",
    ]
    original = parallel.chunk_bounds
    try:
        for slave in ("allegro", "dex3"):
            m = retarget.mapping("human", slave, "fingertip")
            replaced = []
            for b in places:
                parallel.chunk_bounds = _boundary_at(b)
                r = parallel.map_parallel(
                    "human", slave, q, "fingertip", jobs=2, mapping_built=m, min_seconds=0
                )
                replaced.append(r.replaced)
            one = sum(1 for n in replaced if n == parallel.PIECE_FRAMES)
            cells = " | ".join(str(n) for n in replaced)
            lines.append(f"| {slave} | {cells} | {one} of {len(places)} |")
    finally:
        parallel.chunk_bounds = original
    return lines


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--repeats", type=int, default=5, help="rounds of the row timing")
    args = parser.parse_args(argv)
    stamp = time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime())
    print(f"Written by `python benchmarks/contact_detail.py` ({stamp}).\n")
    for line in [*detection_rows(args.repeats), *jump_rows(), *join_rows()]:
        print(line)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
