"""map_parallel: a recording mapped on several processes equals the serial run."""

from __future__ import annotations

import itertools
import multiprocessing
from typing import Any, ClassVar

import numpy as np
import pytest

import retarget
from retarget.errors import InputError, MappingError
from retarget.io.bundled import demo_recording_path, mediapipe_sample_path
from retarget.io.recording import read_recording
from retarget.mappings import parallel
from retarget.mappings.factory import mapping
from retarget.mappings.parallel import check_jobs, map_parallel


def recording(frames: int, seed: int = 5) -> np.ndarray:
    """The demo recording tiled to ``frames`` frames with seeded noise, within the limits."""
    human = retarget.load_hand("human")
    base = read_recording(demo_recording_path()).for_hand(human)
    q = np.tile(base, (frames // len(base) + 1, 1))[:frames]
    q = q + np.random.default_rng(seed).normal(0.0, 0.01, q.shape)
    return np.clip(q, human.lower, human.upper)


@pytest.mark.parametrize("slave", ["dex3", "sdh8"])
def test_fingertip_on_processes_equals_serial(slave: str) -> None:
    q = recording(1000)
    serial = mapping("human", slave, method="fingertip").map(q)
    result = map_parallel("human", slave, q, "fingertip", jobs=3, min_seconds=0)
    assert result.jobs == 3
    assert result.q.shape == serial.q.shape
    np.testing.assert_allclose(result.q, serial.q, rtol=0, atol=1e-6)
    assert result.residual is not None and serial.residual is not None
    np.testing.assert_allclose(result.residual, serial.residual, rtol=0, atol=1e-7)
    assert (result.clamped, result.clamped_frames) == (serial.clamped, serial.clamped_frames)


def test_a_chunk_on_another_branch_is_replaced() -> None:
    # the SDH-like hand's IK settles on another branch from a cold start (about pi apart on
    # a finger's base), so without the continuation the chunks would differ from the serial
    # run: the joined result must not
    q = recording(1000)
    serial = mapping("human", "sdh8", method="fingertip").map(q)
    result = map_parallel("human", "sdh8", q, "fingertip", jobs=2, warmup=0, min_seconds=0)
    assert result.replaced > 0
    np.testing.assert_allclose(result.q, serial.q, rtol=0, atol=1e-6)


def test_post_step_is_stateful_and_equal() -> None:
    q = recording(800)
    kw: dict[str, Any] = {"avoid_collisions": True}
    serial = mapping("human", "allegro", **kw).map(q)
    result = map_parallel("human", "allegro", q, jobs=2, min_seconds=0, **kw)
    assert result.jobs == 2
    np.testing.assert_allclose(result.q, serial.q, rtol=0, atol=1e-5)
    assert result.clamped == serial.clamped


def test_geometric_is_split_and_exact() -> None:
    q = recording(1200)
    small: dict[str, Any] = {"grid": 4, "iterations": 10}  # a small pose table: quick to build
    serial = mapping("human", "dex3", method="geometric", **small).map(q)
    result = map_parallel("human", "dex3", q, "geometric", jobs=2, min_seconds=0, **small)
    assert result.jobs == 2 and result.replaced == 0
    np.testing.assert_allclose(result.q, serial.q, rtol=0, atol=1e-12)
    assert (result.clamped, result.clamped_frames) == (serial.clamped, serial.clamped_frames)


@pytest.mark.parametrize("method", ["subspace", "joint"])
def test_stateless_methods_stay_in_process(method: str) -> None:
    q = recording(3000)
    result = map_parallel("human", "allegro", q, method, jobs=2, min_seconds=0)
    assert result.jobs == 1 and "stateless" in result.why
    np.testing.assert_array_equal(result.q, mapping("human", "allegro", method=method).map(q).q)


def test_keypoints_fingertip_equal_serial() -> None:
    keypoints = np.asarray(np.load(mediapipe_sample_path())["keypoints"], dtype=float)
    serial = mapping("human", "dex3", method="fingertip").map_keypoints(keypoints)
    result = map_parallel(
        "human", "dex3", keypoints, "fingertip", jobs=2, input_kind="keypoints", min_seconds=0
    )
    assert result.jobs == 2
    np.testing.assert_allclose(result.q, serial.q, rtol=0, atol=1e-6)


def test_keypoints_other_methods_fit_in_the_caller() -> None:
    keypoints = np.asarray(np.load(mediapipe_sample_path())["keypoints"], dtype=float)
    small: dict[str, Any] = {"grid": 4, "iterations": 10}
    serial = mapping("human", "dex3", method="geometric", **small).map_keypoints(keypoints)
    result = map_parallel(
        "human",
        "dex3",
        keypoints,
        "geometric",
        jobs=2,
        input_kind="keypoints",
        min_seconds=0,
        **small,
    )
    np.testing.assert_allclose(result.q, serial.q, rtol=0, atol=1e-12)


def test_short_recording_maps_in_process() -> None:
    q = recording(300)
    result = map_parallel("human", "dex3", q, "fingertip", jobs=2)
    assert result.jobs == 1
    serial = mapping("human", "dex3", method="fingertip").map(q)
    np.testing.assert_array_equal(result.q, serial.q)  # same calls, in pieces


@pytest.mark.parametrize("bad", [0, -1, 257, 1.5, True, "2"])
def test_bad_jobs(bad: object) -> None:
    with pytest.raises(MappingError, match="jobs"):
        check_jobs(bad)
    with pytest.raises(MappingError, match="jobs"):
        map_parallel("human", "dex3", recording(10), "fingertip", jobs=bad)  # type: ignore[arg-type]


def test_hands_by_name_only() -> None:
    with pytest.raises(MappingError, match="by name"):
        map_parallel(retarget.load_hand("human"), "dex3", recording(10))  # type: ignore[arg-type]


def test_bad_frames_are_refused_before_any_process() -> None:
    q = recording(600)
    q[7, 3] = np.nan
    with pytest.raises(InputError):
        map_parallel("human", "dex3", q, "fingertip", jobs=2, min_seconds=0)


def test_a_worker_error_is_raised_in_the_caller(monkeypatch: pytest.MonkeyPatch) -> None:
    def fail(*args: object) -> None:
        raise InputError("worker input refused")

    monkeypatch.setattr(parallel, "_run_worker", fail)
    if parallel._context().get_start_method() != "fork":
        pytest.skip("the patched worker reaches only forked processes")
    with pytest.raises(InputError, match="worker input refused"):
        map_parallel("human", "dex3", recording(600), "fingertip", jobs=2, min_seconds=0)


def test_options_reach_the_workers() -> None:
    q = recording(800)
    serial = mapping("human", "dex3", method="fingertip", scale=1.2).map(q)
    result = map_parallel("human", "dex3", q, "fingertip", jobs=2, min_seconds=0, scale=1.2)
    np.testing.assert_allclose(result.q, serial.q, rtol=0, atol=1e-6)


class _Bar:
    """Records what map_parallel reports to its progress bar."""

    made: ClassVar[list[_Bar]] = []

    def __init__(self, total: int | None, description: str, **kwargs: object) -> None:
        self.total, self.description, self.done = total, description, 0
        _Bar.made.append(self)

    def update(self, count: int = 1) -> None:
        self.done += count

    def __enter__(self) -> _Bar:
        return self

    def __exit__(self, *exc: object) -> None:
        pass


@pytest.mark.parametrize("jobs", [1, 2])
def test_progress_counts_every_frame(monkeypatch: pytest.MonkeyPatch, jobs: int) -> None:
    monkeypatch.setattr(parallel, "ProgressBar", _Bar)
    _Bar.made.clear()
    map_parallel("human", "dex3", recording(700), "fingertip", jobs=jobs, min_seconds=0)
    (bar,) = _Bar.made
    assert bar.total == 700 and bar.done == 700
    assert "human -> dex3" in bar.description


def test_spawned_workers_build_their_own_mapping(monkeypatch: pytest.MonkeyPatch) -> None:
    # a caller with several threads gets spawned workers: nothing inherited, all pickled
    monkeypatch.setattr(parallel, "_context", lambda: multiprocessing.get_context("spawn"))
    q = recording(700)
    serial = mapping("human", "dex3", method="fingertip").map(q)
    result = map_parallel("human", "dex3", q, "fingertip", jobs=2, min_seconds=0)
    assert result.jobs == 2
    np.testing.assert_allclose(result.q, serial.q, rtol=0, atol=1e-6)


def test_forked_workers_use_the_callers_mapping(monkeypatch: pytest.MonkeyPatch) -> None:
    if parallel._context().get_start_method() != "fork":
        pytest.skip("workers are spawned here: each builds its own")
    m = mapping("human", "dex3", method="fingertip")

    def build_again(self: object) -> None:
        raise MappingError("a forked worker built its mapping again")

    monkeypatch.setattr(parallel.MappingSpec, "build", build_again)
    q = recording(700)
    result = map_parallel("human", "dex3", q, "fingertip", jobs=2, min_seconds=0, mapping_built=m)
    assert result.jobs == 2
    serial = mapping("human", "dex3", method="fingertip").map(q)
    np.testing.assert_allclose(result.q, serial.q, rtol=0, atol=1e-6)


@pytest.mark.parametrize("frames", [4000, 10_000, 12_345])
@pytest.mark.parametrize("workers", [2, 3, 4])
def test_chunks_give_every_worker_the_same_frames(frames: int, workers: int) -> None:
    """Each worker maps its chunk, the warmup before it (all but the first) and the expected
    continuation after it (all but the last): the same number of frames, within one."""
    warmup = parallel.WARMUP_FRAMES
    bounds = parallel.chunk_bounds(frames, workers, True, warmup)
    assert bounds[0] == 0 and bounds[-1] == frames and len(bounds) == workers + 1
    assert (np.diff(bounds) > 0).all()
    loads = [
        bounds[w + 1]
        - bounds[w]
        + (warmup if w > 0 else 0)
        + (parallel.EXPECTED_CONTINUATION if w < workers - 1 else 0)
        for w in range(workers)
    ]
    assert max(loads) - min(loads) <= 1, loads
    equal = parallel.chunk_bounds(frames, workers, False)
    sizes = np.diff(equal)
    assert sizes.max() - sizes.min() <= 1  # stateless: equal chunks, no continuation


def test_long_chunks_switch_to_long_pieces_and_still_equal_serial() -> None:
    """Past the join region a chunk is mapped in long pieces (fewer calls); a join still
    falls on a piece boundary and the result equals the serial run."""
    q = recording(2400)
    plan = parallel._Plan(parallel.chunk_bounds(len(q), 2, True), "joints", True, 32, 1e-5)
    for worker in (0, 1):
        pieces = plan.pieces(worker)
        assert pieces[0][0] == plan.bounds[worker] and pieces[-1][1] == plan.bounds[worker + 1]
        assert all(a[1] == b[0] for a, b in itertools.pairwise(pieces))
        lengths = [b - a for a, b in pieces]
        early = parallel.JOIN_REGION_FRAMES // parallel.PIECE_FRAMES
        assert set(lengths[:early]) == {parallel.PIECE_FRAMES}
        assert max(lengths[early:]) == parallel.LATE_PIECE_FRAMES
        ends = {b for _, b in pieces}
        span = range(plan.bounds[worker] + 1, plan.bounds[worker + 1] + 1)
        assert ends == {t for t in span if plan.piece_boundary(worker, t)}
    serial = mapping("human", "dex3", method="fingertip").map(q)
    result = map_parallel("human", "dex3", q, "fingertip", jobs=2, min_seconds=0)
    np.testing.assert_allclose(result.q, serial.q, rtol=0, atol=1e-6)
    assert (result.clamped, result.clamped_frames) == (serial.clamped, serial.clamped_frames)


def _shared_with(values: np.ndarray, jobs: int) -> parallel._Shared:
    shared = parallel._Shared(multiprocessing.get_context("spawn"), len(values), 1, jobs)
    q, res, cl, _, _, _, _ = shared.views()
    q[:, 0] = values
    res[:] = values
    cl[:] = 1  # one clamp counted at every frame ("piece" of one frame here)
    return shared


def _continuation(values: list[float], merge: tuple[int, int]) -> dict[str, Any]:
    n = len(values)
    return {
        "merge": merge,
        "q": np.array(values)[:, None],
        "residual": np.array(values),
        "clamped": np.full(n, 10, dtype=np.int64),
        "clamped_frames": np.zeros(n, dtype=np.int64),
    }


def test_assembly_follows_the_chain_of_continuations() -> None:
    # chunks [0, 4), [4, 8), [8, 12); worker 0's continuation never agrees with chunk 1 and
    # joins chunk 2 at frame 10: frames 4-9 are its, 10-11 chunk 2's; worker 1's is unused
    plan = parallel._Plan((0, 4, 8, 12), "joints", True, 0, 1e-5, 1)
    shared = _shared_with(np.arange(12, dtype=float), 3)
    conts: dict[int, dict[str, Any]] = {
        0: _continuation([-4, -5, -6, -7, -8, -9], (10, 2)),
        1: _continuation([99.0], (9, 2)),
        2: {"merge": None},
    }
    q, residual, clamped, _, replaced = parallel._assemble(plan, shared, conts, True)
    np.testing.assert_array_equal(q[:, 0], [0, 1, 2, 3, -4, -5, -6, -7, -8, -9, 10, 11])
    assert residual is not None and residual[5] == -5
    assert replaced == 6
    assert clamped == 4 * 1 + 6 * 10 + 2 * 1


def test_a_continuation_to_the_end_replaces_everything_after() -> None:
    plan = parallel._Plan((0, 3, 6), "joints", True, 0, 1e-5, 1)
    shared = _shared_with(np.arange(6, dtype=float), 2)
    conts: dict[int, dict[str, Any]] = {0: _continuation([7, 8, 9], (6, -1)), 1: {"merge": None}}
    q, _, _, _, replaced = parallel._assemble(plan, shared, conts, False)
    np.testing.assert_array_equal(q[:, 0], [0, 1, 2, 7, 8, 9])
    assert replaced == 3


def test_skipped_only_when_the_chain_passed_the_chunk() -> None:
    plan = parallel._Plan((0, 10, 20, 30), "joints", True, 0, 1e-5, 1)
    pending, end = parallel.PENDING, parallel.END
    reach = np.zeros(3, dtype=np.int64)
    joined = np.full(3, pending, dtype=np.int64)
    reach[0] = 15  # worker 0 still going, inside chunk 1
    assert not parallel._skipped(1, 20, plan, reach, joined)
    reach[0] = 21  # past chunk 1's end without agreeing: worker 1's continuation is unused
    assert parallel._skipped(1, 20, plan, reach, joined)
    assert not parallel._skipped(2, 30, plan, reach, joined)
    joined[0] = 1  # worker 0 joined chunk 1: the chain continues with worker 1
    assert not parallel._skipped(1, 20, plan, reach, joined)
    reach[1] = 31
    assert parallel._skipped(2, 30, plan, reach, joined)
    joined[1] = end  # ran to the end: covers everything after it
    assert parallel._skipped(2, 30, plan, reach, joined)


def test_a_drawn_bar_does_not_turn_fork_into_spawn(monkeypatch: pytest.MonkeyPatch) -> None:
    # tqdm starts a monitor thread with its bar: the start method is chosen before it
    if parallel._context().get_start_method() != "fork":
        pytest.skip("this process already has threads")
    seen: list[str] = []
    run = parallel._run_processes

    def record(ctx: Any, *args: Any) -> Any:
        seen.append(ctx.get_start_method())
        return run(ctx, *args)

    monkeypatch.setattr(parallel, "_run_processes", record)
    map_parallel("human", "dex3", recording(600), "fingertip", jobs=2, min_seconds=0, progress=True)
    assert seen == ["fork"]
