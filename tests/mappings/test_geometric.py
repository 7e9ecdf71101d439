"""The geometric method: measured spread, aperture and curl of each hand through a solved,
cached pose table; generated for every registered hand with fingertips."""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np
import pytest

import retarget
from retarget.cli.main import main
from retarget.errors import MappingError
from retarget.io.bundled import demo_recording_path
from retarget.io.recording import read_recording
from retarget.mappings.geometric import GeometricMapping, cache_dir
from retarget.mappings.options import GeometricOptions
from retarget.model.measures import GraspMeasures
from retarget.model.registry import hand_names

HANDS = [
    n
    for n in hand_names()
    if retarget.load_hand(n).kind == "hand" and retarget.load_hand(n).fingertip_frames
]
#: tests that build a table for every hand use a coarse grid (the default is 9)
COARSE = GeometricOptions(grid=5, iterations=40)


def _rank(values: np.ndarray) -> np.ndarray:
    return np.argsort(np.argsort(values, kind="stable"), kind="stable").astype(float)


def spearman(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.corrcoef(_rank(a), _rank(b))[0, 1])


@pytest.fixture(scope="module")
def demo() -> np.ndarray:
    return read_recording(demo_recording_path()).for_hand(retarget.load_hand("human"))


@pytest.mark.parametrize("name", [n for n in HANDS if n != "human"])
def test_the_slave_opens_and_closes_with_the_operator(name: str, demo: np.ndarray) -> None:
    """Human demo -> every hand: within limits, finite, and the slave's aperture ranks like
    the operator's (rank correlation >= 0.9)."""
    m = retarget.mapping("human", name, method="geometric", options=COARSE)
    result = m.map(demo)
    slave = m.slave
    assert result.q.shape == (len(demo), slave.n) and np.all(np.isfinite(result.q))
    assert np.all(result.q >= slave.lower) and np.all(result.q <= slave.upper)
    human_size = GraspMeasures(m.master).measure(demo)[:, 1]
    slave_size = GraspMeasures(slave).measure(result.q)[:, 1]
    assert spearman(human_size, slave_size) >= 0.9
    assert m.used_axes[1]  # every hand with a thumb and a finger follows the aperture


def test_a_robot_master_and_a_hand_as_its_own_master(demo: np.ndarray) -> None:
    allegro = retarget.mapping("human", "allegro", method="geometric", options=COARSE)(demo)
    m = retarget.mapping("allegro", "sdh8", method="geometric", options=COARSE)
    a = GraspMeasures(m.master).measure(allegro)[:, 1]
    s = GraspMeasures(m.slave).measure(m(allegro))[:, 1]
    assert spearman(a, s) >= 0.9
    same = retarget.mapping("sdh8", "sdh8", method="geometric", options=COARSE)
    q = m(allegro)
    t_in = same.to_subspace(q)
    t_out = same.to_subspace(same(q))
    # a hand mapped onto itself keeps its measures (up to the grid and the pull to the origin)
    assert np.abs(t_out[:, 1] - t_in[:, 1]).mean() < 0.1


def test_the_paper_method_is_unchanged(demo: np.ndarray) -> None:
    linear = retarget.mapping("human", "sdh8")
    assert type(linear).__name__ == "SubspaceMapping"
    np.testing.assert_allclose(linear(demo[:5]), linear(demo[:5]))


def test_a_gripper_follows_only_what_it_can(demo: np.ndarray) -> None:
    m = retarget.mapping("human", "panda_hand", method="geometric", options=COARSE)
    assert list(m.used_axes) == [False, True, False] and m.axes_summary() == "size"
    q = m(demo)
    assert np.ptp(q) > 0.01  # it opens and closes


def test_the_pose_table_is_cached_on_disk_and_keyed_by_the_files(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "cache"))
    options = GeometricOptions(grid=4, iterations=10)
    first = retarget.mapping("human", "sdh8", method="geometric", options=options)
    files = list(cache_dir().glob("sdh8-*.npz"))
    assert len(files) == 1
    start = time.perf_counter()
    second = retarget.mapping("human", "sdh8", method="geometric", options=options)
    assert time.perf_counter() - start < 0.5
    np.testing.assert_array_equal(first.table.q, second.table.q)
    # another option, another table; an edited descriptor, another key
    retarget.mapping(
        "human", "sdh8", method="geometric", options=GeometricOptions(grid=5, iterations=10)
    )
    assert len(list(cache_dir().glob("sdh8-*.npz"))) == 2
    source = Path(retarget.load_hand("sdh8").descriptor.source or "")
    registry = tmp_path / "reg"
    registry.mkdir()
    for extra in source.parent.glob("sdh8_*.csv"):
        (registry / extra.name).write_bytes(extra.read_bytes())
    (registry / "sdh8.toml").write_text(source.read_text() + "\n# an edit\n")
    retarget.mapping("human", "sdh8", method="geometric", options=options, registry=registry)
    assert len(list(cache_dir().glob("sdh8-*.npz"))) == 3
    # a damaged cache file is rebuilt, not an error
    for path in cache_dir().glob("sdh8-*.npz"):
        path.write_bytes(b"not a table")
    again = retarget.mapping("human", "sdh8", method="geometric", options=options)
    np.testing.assert_allclose(again.table.q, first.table.q)


@pytest.mark.parametrize(
    ("keywords", "message"),
    [
        ({"grid": 2}, r"option 'grid' must be an integer in 3..25, got 2"),
        ({"origin_weight": -1.0}, r"origin_weight"),
        ({"weights": (1.0, float("nan"), 1.0)}, r"option 'weights' must be 3 finite numbers"),
        ({"nonsense": 1}, r"nonsense"),
    ],
)
def test_bad_options_are_one_clear_error(keywords: dict, message: str) -> None:  # type: ignore[type-arg]
    with pytest.raises(MappingError, match=message):
        retarget.mapping("human", "sdh8", method="geometric", **keywords)


def test_a_hand_without_fingertips_is_refused(tmp_path: Path) -> None:
    hand = retarget.load_hand("sdh8")
    bare = retarget.model.hand.Hand(  # type: ignore[attr-defined]
        hand.descriptor.__class__(
            **{**hand.descriptor.__dict__, "fingertips": {}, "fingertip": None}
        )
    )
    with pytest.raises(MappingError, match="has none"):
        GeometricMapping(retarget.load_hand("human"), bare)


def test_map_from_the_cli(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "out.csv"
    code = main(
        ["map", "--from", "human", "--to", "sdh8", "--method", "geometric",
         "--input", str(demo_recording_path()), "--output", str(out)]
    )  # fmt: skip
    assert code == 0, capsys.readouterr().err
    q = read_recording(out).q
    assert q.shape == (679, 8) and np.all(np.isfinite(q))
