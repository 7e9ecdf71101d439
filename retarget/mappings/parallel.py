"""Map a long recording on several processes, equal to the serial run within a tolerance.

:func:`map_parallel` takes the mapping's constructor arguments (hand *names*, method, options,
calibration, registry: MuJoCo and Pinocchio objects do not pickle), builds the mapping once in
the calling process (checks, preprocessing) and once in every worker process, splits the
recording into ``jobs`` contiguous chunks and maps them at the same time.

**Which methods gain.** ``subspace`` and ``joint`` are stateless per frame and run at about
20 M frames/s, memory-bound: starting processes and copying the frames to them and back costs
more than the mapping itself, so they always map in the calling process (``jobs`` is then
ignored; :attr:`ParallelResult.jobs` is 1). With the contact post-step (``avoid_collisions`` /
``pinch``, 10-50 us per frame, warm-started) they are split like the others. ``geometric``
without the post-step is stateless too (about 12 us per frame); ``fingertip`` (100-300 us per
frame) and every post-step carry warm-start state from frame to frame. A recording whose serial
run would take less than :data:`MIN_PARALLEL_SECONDS` (estimated from :data:`US_PER_FRAME`) is
mapped in the calling process.

**Warm starts.** A stateful method's result at a frame depends on the frames before it (the IK
starts from the previous frame's pose, and joint limits give it several local solutions: a
chunk started cold can settle on another branch and stay there for hundreds of frames). So
each worker first maps ``warmup`` frames before its chunk (discarded), maps its chunk, and then
*continues* past its end, frame by frame, comparing its poses with those the next chunk's
worker wrote, until they agree within ``tolerance`` (rad, or m for prismatic joints) on
:data:`CONFIRM_FRAMES` frames in a row. From there on the next chunk's state equals the one a
serial run would have (within the tolerance), so its frames are kept; before it the
continuing worker's frames replace them. A chunk that never agrees is replaced entirely by the
continuation (worst case: the serial run's time, never another branch). At each join the two
states agree within ``tolerance``; after it the result differs from the serial run's only as
much as the serial run itself moves when its state is nudged by that much: on the Dex3 and the
SDH-like hands 1e-15 rad (tested); on the Allegro, whose fingertip IK turns tiny differences
into different steps, about as much as its serial result moves when the input is perturbed by
1e-9 rad (on the 10k-frame benchmark recording, Dec 2026: 0.24 rad and 0.9 mm of residual for
that perturbation, 0.24 rad and 1.1 mm between 4 processes and one).

Keypoint input: the fingertip method takes the keypoints' fingertips directly (per frame, no
state), so they are split like joint values; for the other methods the human model is fitted
to the keypoints in the calling process (the fit is warm-started and keeps a running operator
scale: it is not split) and the fitted joint values are mapped in parallel.

Workers are started with ``fork`` where the calling process has a single thread (they inherit
the loaded hands: a worker is ready in milliseconds) and with ``spawn`` otherwise (each worker
then imports the package and builds its mapping, about 1 s for the fingertip method).
"""

from __future__ import annotations

import math
import multiprocessing
import os
import threading
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from retarget import errors
from retarget.errors import InputError, MappingError
from retarget.mappings.base import FloatArray, Mapping, MappingResult
from retarget.mappings.factory import mapping, method_named
from retarget.mappings.keypoint_layouts import KeypointLayout, layout_named, to_mediapipe
from retarget.mappings.options import resolve_options
from retarget.model.calibration import Calibration
from retarget.model.registry import RegistryArg
from retarget.progress import ProgressBar

#: The most processes :func:`map_parallel` starts (a larger ``jobs`` is an error).
MAX_JOBS = 256
#: Frames mapped before a chunk (discarded) so its warm start is close to the serial run's.
WARMUP_FRAMES = 32
#: Consecutive frames a continuation must agree with the next chunk on before that chunk's
#: frames are taken as the serial run's.
CONFIRM_FRAMES = 3
#: Default agreement tolerance [rad, or m for prismatic joints] per joint value.
TOLERANCE = 1e-5
#: Frames per call inside a worker's own chunk near its start, where a continuation may join
#: it (joins fall on piece boundaries: the chunk's clamp counts are kept per piece).
PIECE_FRAMES = 64
#: How far into a chunk its pieces are :data:`PIECE_FRAMES` long; beyond, :data:`LATE_PIECE_FRAMES`
#: (a call of the fingertip method costs about 0.3 ms besides its frames: 5-10 % of a
#: chunk in 64-frame calls). A continuation longer than this joins at a late piece's end.
JOIN_REGION_FRAMES = 512
#: Frames per call in a chunk beyond :data:`JOIN_REGION_FRAMES` (a multiple of
#: :data:`PIECE_FRAMES`).
LATE_PIECE_FRAMES = 512
#: Frames per call of a continuation (a call of one frame costs the fingertip method 0.35 ms
#: more than a frame of a longer call); divides :data:`PIECE_FRAMES`, so joins stay aligned.
CONTINUE_FRAMES = 8
#: Frames per call of a serial run (no joins: only the progress bar needs pieces, and each
#: call of the fingertip method costs about 0.35 ms besides its frames).
SERIAL_PIECE_FRAMES = 512
#: Frames per call of a stateless method (geometric: vectorised over frames).
STATELESS_PIECE_FRAMES = 2048
#: Frames a continuation typically maps before it joins the next chunk: one piece (it joins
#: at a piece boundary of that chunk). Measured with the chunk boundary at 17 places of the
#: 10k-frame benchmark recording: 64 frames at 11 of 17 on the Allegro (128-448 at the
#: others, a stretch where a cold start takes another branch) and at 17 of 17 on the Dex3.
#: Earlier chunks are that much shorter.
EXPECTED_CONTINUATION = PIECE_FRAMES
#: The fewest frames a worker's chunk gets (fewer frames: fewer workers).
MIN_CHUNK_FRAMES = 256
#: Rough cost of one frame by method [us], one core (``retarget bench``): decides whether
#: processes are worth starting. The contact post-step adds :data:`POST_STEP_US`.
US_PER_FRAME: dict[str, float] = {
    "subspace": 0.05,
    "joint": 0.1,
    "geometric": 12.0,
    "fingertip": 150.0,
}
POST_STEP_US = 20.0
#: A serial run estimated shorter than this [s] is not split (process start-up and copying).
MIN_PARALLEL_SECONDS = 0.25
#: A continuation's state in the shared ``joined`` array: still running, ran to the end, not
#: needed (else: the chunk it joined).
PENDING, END, ABANDONED = -2, -1, -3
#: Methods that never gain from processes without a post-step (stateless, memory-bound).
IN_PROCESS_METHODS = ("subspace", "joint")


@dataclass(frozen=True)
class MappingSpec:
    """What a worker needs to build its own mapping: the arguments of
    :func:`retarget.mappings.factory.mapping`, by name (everything here pickles)."""

    master: str
    slave: str
    method: str = "subspace"
    calibration: Calibration | str | None = None
    registry: tuple[str, ...] | None = None
    options: Any = None

    def build(self) -> Mapping:
        """The mapping (built from scratch; the hands come from the registry's cache)."""
        return mapping(
            self.master,
            self.slave,
            method=self.method,
            calibration=self.calibration,
            registry=list(self.registry) if self.registry is not None else None,
            options=self.options,
        )


@dataclass(frozen=True)
class ParallelResult(MappingResult):
    """A :class:`~retarget.mappings.base.MappingResult` and how it was made: ``jobs`` processes
    (1: mapped in the calling process), ``why`` (one line), ``replaced`` frames of chunks whose
    cold start differed from the serial run and were replaced by a continuation."""

    jobs: int = 1
    why: str = ""
    replaced: int = 0


def default_jobs() -> int:
    """Every core this process may run on."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except (AttributeError, OSError):
        return max(1, os.cpu_count() or 1)


def check_jobs(jobs: object) -> int:
    """``jobs`` as a whole number of processes in 1..:data:`MAX_JOBS` (None: every core); a
    :class:`~retarget.errors.MappingError` otherwise."""
    if jobs is None:
        return default_jobs()
    if isinstance(jobs, bool) or not isinstance(jobs, (int, np.integer)):
        raise MappingError(
            f"jobs must be a whole number of processes (1 to {MAX_JOBS}), got {jobs!r}"
        )
    if not 1 <= int(jobs) <= MAX_JOBS:
        raise MappingError(
            f"jobs {int(jobs)}: give 1 to {MAX_JOBS} processes (1: no extra processes; "
            f"this machine has {default_jobs()} cores)"
        )
    return int(jobs)


def _hand_name(hand: object, role: str) -> str:
    if isinstance(hand, str):
        return hand
    raise MappingError(
        f"map_parallel builds the mapping in every process from hand names: give the {role} "
        f"by name (e.g. 'human'), not a {type(hand).__name__}"
    )


def _registry(registry: RegistryArg) -> tuple[str, ...] | None:
    if registry is None:
        return None
    if isinstance(registry, (str, Path)):
        return (str(registry),)
    return tuple(str(r) for r in registry)


def estimated_seconds(m: Mapping, frames: int) -> float:
    """The serial run's rough time [s] for ``frames`` frames of mapping ``m``."""
    us = US_PER_FRAME.get(m.method, 100.0)
    if getattr(m, "post", None) is not None:
        us += POST_STEP_US
    return frames * us * 1e-6


def stateful(m: Mapping) -> bool:
    """True when a frame's result depends on the frames before it (warm starts)."""
    return m.method == "fingertip" or getattr(m, "post", None) is not None


# --------------------------------------------------------------------------- preprocessing
def _work(
    m: Mapping, frames: ArrayLike, input_kind: str, layout: str | KeypointLayout, side: str | None
) -> tuple[str, FloatArray]:
    """What the workers map, computed in the calling process: ("tips", human fingertips
    (T, k, 3) [m]) for keypoints into the fingertip method, ("joints", master joint values
    (T, n)) otherwise."""
    if input_kind not in ("joints", "keypoints"):
        raise MappingError(f"input_kind must be 'joints' or 'keypoints', got {input_kind!r}")
    if input_kind == "keypoints":
        own = m.check_keypoint_side(side)
        points = np.asarray(to_mediapipe(frames, layout), dtype=float)
        if points.ndim != 3:
            raise InputError(f"keypoints: expected shape (T, k, 3), got {points.shape}")
        if m.method == "fingertip":
            return "tips", np.asarray(m.keypoint_tips(points, own))  # type: ignore[attr-defined]
        return "joints", np.asarray(m.keypoint_fit.fit(points), dtype=float)
    q = m.master.check_frames(frames)
    if q.ndim != 2:
        raise InputError(
            f"{m.master.name} joint values: expected a recording (T, {m.master.n}), got shape "
            f"{q.shape}"
        )
    # the fingertip method too: each worker's m.map runs the master's FK of its own frames (in
    # parallel; a hand onto itself keeps its exact identity)
    return "joints", np.ascontiguousarray(q, dtype=float)


def _call(m: Mapping, kind: str, x: FloatArray) -> MappingResult:
    return m.map_tips(x) if kind == "tips" else m.map(x)  # type: ignore[attr-defined]


def _serial(m: Mapping, kind: str, work: FloatArray, bar: ProgressBar, why: str) -> ParallelResult:
    """The whole recording in the calling process, in pieces (for the progress bar; the
    mapping's state carries over from piece to piece, so the result is one call's)."""
    m.reset()
    frames = work.shape[0]
    piece = max(piece_frames(m), SERIAL_PIECE_FRAMES)  # a bar step every 0.1-0.3 s
    if frames <= piece:
        r = _call(m, kind, work)
        bar.update(frames)
        return ParallelResult(r.q, r.clamped, r.clamped_frames, r.residual, jobs=1, why=why)
    parts, residuals, clamped, clamped_frames = [], [], 0, 0
    for start in range(0, frames, piece):
        r = _call(m, kind, work[start : start + piece])
        parts.append(r.q)
        if r.residual is not None:
            residuals.append(r.residual)
        clamped += r.clamped
        clamped_frames += r.clamped_frames
        bar.update(r.q.shape[0])
    residual = np.concatenate(residuals) if residuals else None
    return ParallelResult(np.concatenate(parts), clamped, clamped_frames, residual, jobs=1, why=why)


def piece_frames(m: Mapping) -> int:
    """Frames per call: :data:`PIECE_FRAMES` where frames carry state (the progress and the
    joins of continuations go by pieces), :data:`STATELESS_PIECE_FRAMES` otherwise (fewer
    calls of a vectorised method)."""
    return PIECE_FRAMES if stateful(m) else STATELESS_PIECE_FRAMES


# --------------------------------------------------------------------------- workers
def chunk_bounds(
    frames: int, workers: int, continues: bool, warmup: int = WARMUP_FRAMES
) -> tuple[int, ...]:
    """Where the chunks start and end, sized so the workers finish together: with
    continuations (stateful methods) every worker but the last also maps the continuation a
    worker typically maps past its end (:data:`EXPECTED_CONTINUATION` frames, at most a
    quarter of a chunk) and every worker but the first the ``warmup`` frames before its
    chunk; each chunk is that much shorter."""
    if not continues or workers == 1:
        length = frames / workers
        return (*(round(i * length) for i in range(workers)), frames)
    extra = min(EXPECTED_CONTINUATION, frames // (4 * workers))
    warm = min(warmup, frames // (4 * workers))
    # the last chunk x frames: the first x + warm - extra, the others x - extra (each worker
    # then maps x + warm frames in all)
    last = (frames - warm + (workers - 1) * extra) / workers
    lengths = [last + warm - extra, *([last - extra] * (workers - 2))]
    starts, at = [0], 0.0
    for length in lengths:
        at += max(length, 1.0)
        starts.append(round(at))
    return (*starts, frames)


@dataclass(frozen=True)
class _Plan:
    """The chunks: worker ``w`` owns frames ``bounds[w]:bounds[w + 1]``."""

    bounds: tuple[int, ...]
    kind: str
    stateful: bool
    warmup: int
    tolerance: float
    piece: int = PIECE_FRAMES

    def owner(self, frame: int) -> int:
        """The worker whose chunk holds ``frame``."""
        return int(np.searchsorted(self.bounds, frame, side="right")) - 1

    def _late(self) -> bool:
        """Whether chunks switch to :data:`LATE_PIECE_FRAMES` past the join region (stateful
        methods in pieces of :data:`PIECE_FRAMES`; a stateless method's pieces never join)."""
        return self.stateful and self.piece == PIECE_FRAMES

    def pieces(self, worker: int) -> list[tuple[int, int]]:
        """The (start, stop) frames of each call of ``worker``'s own chunk: :attr:`piece`
        frames each for the first :data:`JOIN_REGION_FRAMES`, then (stateful methods)
        :data:`LATE_PIECE_FRAMES`."""
        start, stop = self.bounds[worker], self.bounds[worker + 1]
        out, a = [], start
        while a < stop:
            late = self._late() and a - start >= JOIN_REGION_FRAMES
            b = min(a + (LATE_PIECE_FRAMES if late else self.piece), stop)
            out.append((a, b))
            a = b
        return out

    def piece_boundary(self, worker: int, frame: int) -> bool:
        """True when a piece of ``worker``'s chunk ends at ``frame`` (a join may happen
        there: the chunk's counts are kept per piece)."""
        start, stop = self.bounds[worker], self.bounds[worker + 1]
        offset = frame - start
        if frame == stop:
            return True
        if not self._late() or offset <= JOIN_REGION_FRAMES:
            return offset % self.piece == 0
        return (offset - JOIN_REGION_FRAMES) % LATE_PIECE_FRAMES == 0


class _Shared:
    """Arrays every process sees: the chunks' poses, residuals and per-piece clamp counts
    (at each piece's first frame), each worker's progress and how far its continuation has
    gone without agreeing."""

    def __init__(self, ctx: Any, frames: int, n: int, jobs: int) -> None:
        self.frames, self.n = frames, n
        self.raw = (
            ctx.RawArray("d", max(1, frames * n)),
            ctx.RawArray("d", max(1, frames)),
            ctx.RawArray("q", max(1, frames)),
            ctx.RawArray("q", max(1, frames)),
            ctx.RawArray("q", jobs),
            ctx.RawArray("q", jobs),
            ctx.RawArray("q", jobs),
        )
        np.frombuffer(self.raw[6], dtype=np.int64)[:] = PENDING

    def views(self) -> tuple[FloatArray, FloatArray, Any, Any, Any, Any, Any]:
        q, res, cl, cf, done, reach, joined = self.raw
        return (
            np.frombuffer(q, dtype=np.float64)[: self.frames * self.n].reshape(self.frames, self.n),
            np.frombuffer(res, dtype=np.float64)[: self.frames],
            np.frombuffer(cl, dtype=np.int64)[: self.frames],
            np.frombuffer(cf, dtype=np.int64)[: self.frames],
            np.frombuffer(done, dtype=np.int64),
            np.frombuffer(reach, dtype=np.int64),
            np.frombuffer(joined, dtype=np.int64),
        )


def _worker(
    index: int,
    spec: MappingSpec,
    plan: _Plan,
    work: FloatArray,
    shared: _Shared,
    results: Any,
    built: Mapping | None = None,
) -> None:
    """One worker process: its chunk, then its continuation (see the module docstring); puts
    ``(index, "ok", continuation)`` or ``(index, "error", (class name, message))``.
    ``built``: the calling process's mapping, when the worker was forked from it (its copy
    is used instead of building another)."""
    try:
        results.put((index, "ok", _run_worker(index, spec, plan, work, shared, built)))
    except KeyboardInterrupt:
        pass
    except Exception as exc:  # reported to the calling process, which raises it
        results.put((index, "error", (type(exc).__name__, str(exc))))


def _run_worker(
    index: int,
    spec: MappingSpec,
    plan: _Plan,
    work: FloatArray,
    shared: _Shared,
    built: Mapping | None = None,
) -> dict[str, Any]:
    q_out, res_out, cl_out, cf_out, done, _, _ = shared.views()
    m = built if built is not None else spec.build()
    m.reset()
    start, stop = plan.bounds[index], plan.bounds[index + 1]
    frames = work.shape[0]
    if plan.stateful and start > 0 and plan.warmup > 0:
        _call(m, plan.kind, work[max(0, start - plan.warmup) : start])
    for a, b in plan.pieces(index):
        r = _call(m, plan.kind, work[a:b])
        q_out[a:b] = r.q
        if r.residual is not None:
            res_out[a:b] = r.residual
        cl_out[a], cf_out[a] = r.clamped, r.clamped_frames
        done[index] = b
    last = len(plan.bounds) - 2
    if not plan.stateful or index == last:
        return {"merge": None}
    return _continue(index, m, plan, work, shared, stop, frames)


def _continue(
    index: int, m: Mapping, plan: _Plan, work: FloatArray, shared: _Shared, t: int, frames: int
) -> dict[str, Any]:
    """Map on past the chunk's end, :data:`CONTINUE_FRAMES` frames per call (never across a
    chunk's start, so calls stay aligned with every chunk's pieces), until the poses agree with
    a later chunk's on :data:`CONFIRM_FRAMES` frames in a row and a call ends on a piece
    boundary of that chunk (or until the end). Returns the continuation's frames, its clamp
    counts per call (at each call's first frame) and where it joined (frame, chunk)."""
    q_out, _, _, _, done, reach, joined = shared.views()
    own_stop = t
    qs: list[Any] = []
    residuals: list[float] = []
    clamped: list[int] = []
    clamped_frames: list[int] = []
    agree = 0
    agree_chunk = -1
    while t < frames:
        if _skipped(index, own_stop, plan, reach, joined):
            joined[index] = ABANDONED
            return {"merge": None}
        owner = plan.owner(t)
        stop = min(t + CONTINUE_FRAMES, plan.bounds[owner + 1])
        r = _call(m, plan.kind, work[t:stop])
        n = stop - t
        while int(done[owner]) < stop:  # the owner has not written these frames yet
            time.sleep(0.0005)
        qs.extend(r.q)
        residuals.extend(r.residual if r.residual is not None else np.full(n, np.nan))
        clamped.extend([r.clamped] + [0] * (n - 1))
        clamped_frames.extend([r.clamped_frames] + [0] * (n - 1))
        close = np.max(np.abs(r.q - q_out[t:stop]), axis=1) <= plan.tolerance
        if owner != agree_chunk:
            agree, agree_chunk = 0, owner
        for ok in close.tolist():
            agree = agree + 1 if ok else 0
        t = stop
        reach[index] = t
        if agree >= CONFIRM_FRAMES and plan.piece_boundary(owner, t):
            joined[index] = owner
            return _continuation(qs, residuals, clamped, clamped_frames, (t, owner))
    joined[index] = END
    return _continuation(qs, residuals, clamped, clamped_frames, (frames, -1))


def _skipped(index: int, own_stop: int, plan: _Plan, reach: Any, joined: Any) -> bool:
    """True when the result will never use worker ``index``'s continuation: the chain of
    continuations from chunk 0 (each joining a later chunk, whose worker continues from its
    end) has passed this chunk's end (a chain member joined a later chunk, or the one still
    running has mapped past it without agreeing)."""
    w = 0
    while True:
        if w >= index:
            return False  # the chain reaches this worker's chunk (or has not passed it)
        state = int(joined[w])
        if state == PENDING:
            return int(reach[w]) > own_stop
        if state < 0:  # ran to the end (or was itself skipped: then an earlier one covers it)
            return True
        w = state


def _continuation(
    qs: list[Any], residuals: list[float], clamped: list[int], frames: list[int], merge: Any
) -> dict[str, Any]:
    return {
        "merge": merge,
        "q": np.array(qs),
        "residual": np.array(residuals, dtype=float),
        "clamped": np.array(clamped, dtype=np.int64),
        "clamped_frames": np.array(frames, dtype=np.int64),
    }


def _assemble(
    plan: _Plan, shared: _Shared, continuations: dict[int, dict[str, Any]], has_residual: bool
) -> tuple[FloatArray, FloatArray | None, int, int, int]:
    """The serial run's frames from the chunks and continuations: chunk 0 as written; from
    each chunk's end its worker's continuation up to where it joined a later chunk, that
    chunk from there to its end, and so on. Returns (q, residual, clamped values, clamped
    frames, frames replaced)."""
    q_out, res_out, cl_out, cf_out, _, _, _ = shared.views()
    frames = q_out.shape[0]
    q = q_out.copy()
    residual = res_out.copy() if has_residual else None
    if not plan.stateful:  # the chunks as written
        return q, residual, int(cl_out.sum()), int(cf_out.sum()), 0
    clamped = int(cl_out[: plan.bounds[1]].sum())
    clamped_frames = int(cf_out[: plan.bounds[1]].sum())
    replaced = 0
    w, t = 0, plan.bounds[1]
    while t < frames:
        cont = continuations[w]
        joined, chunk = cont["merge"]
        n = joined - t
        q[t:joined] = cont["q"][:n]
        if residual is not None:
            residual[t:joined] = cont["residual"][:n]
        clamped += int(cont["clamped"][:n].sum())
        clamped_frames += int(cont["clamped_frames"][:n].sum())
        replaced += n
        if chunk < 0:
            break
        end = plan.bounds[chunk + 1]
        clamped += int(cl_out[joined:end].sum())
        clamped_frames += int(cf_out[joined:end].sum())
        w, t = chunk, end
    return q, residual, clamped, clamped_frames, replaced


def _context() -> Any:
    """``fork`` when this process has a single thread, ``spawn`` otherwise. tqdm's monitor
    thread (a progress bar's, which outlives it) is not counted: it only sleeps and updates
    bars, which a forked worker never draws; the choice is made before this call's own bar."""
    others = [t for t in threading.enumerate() if type(t).__name__ != "TMonitor"]
    if "fork" in multiprocessing.get_all_start_methods() and len(others) == 1:
        return multiprocessing.get_context("fork")
    return multiprocessing.get_context("spawn")


def _run_processes(
    ctx: Any,
    spec: MappingSpec,
    plan: _Plan,
    work: FloatArray,
    n_out: int,
    bar: ProgressBar,
    built: Mapping | None = None,
) -> tuple[dict[int, dict[str, Any]], _Shared]:
    """Start a worker per chunk and wait for all; ``built``: the mapping of this process,
    handed to forked workers (a forked worker's copy is ready at once; spawned workers
    build their own, about 1 s for the fingertip method)."""
    jobs = len(plan.bounds) - 1
    shared = _Shared(ctx, work.shape[0], n_out, jobs)
    results = ctx.SimpleQueue()
    inherit = built if ctx.get_start_method() == "fork" else None
    processes = [
        ctx.Process(
            target=_worker, args=(w, spec, plan, work, shared, results, inherit), daemon=True
        )
        for w in range(jobs)
    ]
    continuations: dict[int, dict[str, Any]] = {}
    _, _, _, _, done, _, _ = shared.views()
    done[:] = plan.bounds[:-1]  # nothing written yet
    reported = 0
    try:
        for p in processes:
            p.start()
        while len(continuations) < jobs:
            while not results.empty():
                w, status, payload = results.get()
                if status == "error":
                    name, message = payload
                    cls = getattr(errors, name, None)
                    if not (isinstance(cls, type) and issubclass(cls, errors.RetargetError)):
                        cls = MappingError
                        message = f"worker process {w}: {name}: {message}"
                    raise cls(message)
                continuations[w] = payload
            now = int(sum(int(done[w]) - plan.bounds[w] for w in range(jobs)))
            bar.update(now - reported)
            reported = now
            if len(continuations) == jobs:
                break
            for w, p in enumerate(processes):
                if w not in continuations and not p.is_alive() and results.empty():
                    raise MappingError(
                        f"worker process {w} of {jobs} stopped (exit code {p.exitcode}) "
                        "before it reported; map with jobs=1 to see why"
                    )
            time.sleep(0.005)
    finally:
        for p in processes:
            if p.is_alive():
                p.terminate()
        for p in processes:
            p.join()
    return continuations, shared


def map_parallel(
    master: str,
    slave: str,
    frames: ArrayLike,
    method: str = "subspace",
    *,
    jobs: int | None = None,
    calibration: Calibration | str | Path | None = None,
    registry: RegistryArg = None,
    options: object | None = None,
    input_kind: str = "joints",
    layout: str | KeypointLayout = "mediapipe",
    side: str | None = None,
    warmup: int = WARMUP_FRAMES,
    tolerance: float = TOLERANCE,
    min_seconds: float = MIN_PARALLEL_SECONDS,
    progress: bool | None = None,
    mapping_built: Mapping | None = None,
    **keywords: Any,
) -> ParallelResult:
    """Map a recording ``frames`` ((T, n_master) joint values [rad, m], or (T, k, 3) keypoints
    [m] with ``input_kind="keypoints"`` in ``layout``) from ``master`` to ``slave`` by
    ``method`` on ``jobs`` processes (None: every core), equal to
    ``mapping(master, slave, method, ...).map(frames)`` within ``tolerance`` per joint value
    (see the module docstring). ``calibration``, ``registry``, ``options`` and ``keywords``
    are :func:`~retarget.mappings.factory.mapping`'s. A recording whose serial run is
    estimated below ``min_seconds`` [s], and the stateless ``subspace`` and ``joint``
    methods, map in this process. ``progress``: a bar on stderr (None: when stderr is a
    terminal). ``mapping_built``: the same mapping already built in this process (saves
    building it again; it is reset)."""
    jobs = check_jobs(jobs)
    if not (isinstance(warmup, int) and warmup >= 0):
        raise MappingError(f"warmup must be a whole number of frames >= 0, got {warmup!r}")
    if not (isinstance(tolerance, (int, float)) and math.isfinite(tolerance) and tolerance > 0):
        raise MappingError(f"tolerance must be a positive number [rad or m], got {tolerance!r}")
    chosen = method_named(method)
    resolved = options
    if keywords:
        resolved = resolve_options(chosen.options_type, options, keywords, chosen.name)
    spec = MappingSpec(
        _hand_name(master, "master"),
        _hand_name(slave, "slave"),
        chosen.name,
        str(calibration) if isinstance(calibration, Path) else calibration,
        _registry(registry),
        resolved,
    )
    m = mapping_built if mapping_built is not None else spec.build()
    ctx = _context()
    if isinstance(layout, str):
        layout = layout_named(layout)
    if m.method in IN_PROCESS_METHODS and not stateful(m) and input_kind in ("joints", "keypoints"):
        # stateless and memory-bound: exactly the mapping's own call (no copies)
        m.reset()
        r = (
            m.map_keypoints(frames, layout=layout, side=side)
            if input_kind == "keypoints"
            else m.map(frames)
        )
        why = f"{m.method} is stateless and memory-bound: one process"
        return ParallelResult(r.q, r.clamped, r.clamped_frames, r.residual, jobs=1, why=why)
    kind, work = _work(m, frames, input_kind, layout, side)
    total = work.shape[0]
    workers = min(jobs, max(1, total // MIN_CHUNK_FRAMES))
    with ProgressBar(total, f"map {m.master.name} -> {m.slave.name} ({m.method})",
                     unit="frame", enabled=progress) as bar:  # fmt: skip
        if workers == 1:
            why = "jobs 1" if jobs == 1 else f"{total} frames: one process"
            return _serial(m, kind, work, bar, why)
        if estimated_seconds(m, total) < min_seconds:
            return _serial(m, kind, work, bar, f"short ({total} frames): one process")
        bounds = chunk_bounds(total, workers, stateful(m), warmup)
        plan = _Plan(bounds, kind, stateful(m), warmup, float(tolerance), piece_frames(m))
        continuations, shared = _run_processes(ctx, spec, plan, work, m.slave.n, bar, m)
        has_residual = m.method == "fingertip"
        q, residual, clamped, clamped_frames, replaced = _assemble(
            plan, shared, continuations, has_residual
        )
        bar.update(total - bar.done)
    return ParallelResult(
        q,
        clamped,
        clamped_frames,
        residual,
        jobs=workers,
        why=f"{workers} processes",
        replaced=replaced,
    )


__all__: list[str] = [
    "MAX_JOBS",
    "MappingSpec",
    "ParallelResult",
    "check_jobs",
    "default_jobs",
    "estimated_seconds",
    "map_parallel",
    "stateful",
]
