"""Both pairs of a bimanual session in one scene (issue 16): BimanualViewer from Python, and
`view` / `render` with --left/--right."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import retarget
from retarget.cli.main import main
from retarget.errors import ViewerError
from retarget.io.bundled import demo_recording_path
from retarget.io.recording import Recording, read_recording, write_recording
from retarget.viewer.bimanual import BimanualViewer, render_bimanual_html
from retarget.viewer.pair_viewer import ROOT
from retarget.viewer.session import prepare_bimanual


@pytest.fixture(scope="module")
def pairs() -> tuple[retarget.Mapping, retarget.Mapping]:
    return retarget.mapping("human_left", "allegro_left"), retarget.mapping("human", "sdh8")


def _world_x(viewer: BimanualViewer, side: str) -> float:
    """y of a side's root in the world [m]."""
    return float(viewer.pairs[side]._root_pose()[1, 3])


def test_two_pairs_stand_side_by_side_each_with_labels_and_cube(
    pairs: tuple[retarget.Mapping, retarget.Mapping],
) -> None:
    left, right = pairs
    viewer = BimanualViewer((left.master, left.slave, "subspace"), (right.master, right.slave))
    tree = viewer.window.tree["meshcat"]["retarget"]
    for side in ("left", "right"):
        node = tree[side]
        assert {"master", "slave", "labels", "subspace", "numbers"} <= set(node)
        assert {"master", "slave", "side"} <= set(node["labels"])
    assert _world_x(viewer, "left") < 0 < _world_x(viewer, "right")
    # the pairs do not overlap: the left pair's slave stands left of the right pair's master
    left_slave = _world_x(viewer, "left") + viewer.pairs["left"].layout.spacing / 2
    right_master = _world_x(viewer, "right") - viewer.pairs["right"].layout.spacing / 2
    assert left_slave + 0.15 < right_master


def test_update_moves_each_side_by_its_own_joints(
    pairs: tuple[retarget.Mapping, retarget.Mapping],
) -> None:
    left, right = pairs
    viewer = BimanualViewer((left.master, left.slave), (right.master, right.slave))
    ql = left.master.origin.copy()
    ql[left.master.joint_names.index("index_mcp")] += 0.7
    qr = right.master.origin
    sent = viewer.update((ql, left(ql)), (qr, right(qr)))
    assert sent > 0
    # the right side did not change: a second identical frame sends nothing
    assert viewer.update((ql, left(ql)), (qr, right(qr))) == 0
    moved = viewer.pairs["left"].frame_transforms(ql, left(ql))
    still = viewer.pairs["right"].frame_transforms(qr, right(qr))
    assert all(p.startswith(f"{ROOT}/left/") for p in moved)
    assert all(p.startswith(f"{ROOT}/right/") for p in still)
    with pytest.raises(ViewerError, match="q_master, q_slave"):
        viewer.update((ql,), (qr, right(qr)))


def test_render_bimanual_animates_both_sides(
    pairs: tuple[retarget.Mapping, retarget.Mapping],
) -> None:
    left, right = pairs
    q = read_recording(demo_recording_path()).for_hand(left.master)[::60]
    viewer = BimanualViewer((left.master, left.slave), (right.master, right.slave))
    page = render_bimanual_html(viewer, (q, left(q)), (q, right(q)))
    assert "left:" in page and "right:" in page and page.count('id="retarget-numbers"') == 1
    assert "left   master" in page and "right  slave" in page
    with pytest.raises(ViewerError, match="one frame each"):
        render_bimanual_html(viewer, (q, left(q)), (q[:3], right(q[:3])))


def test_prepare_bimanual_cuts_to_the_shorter_recording(tmp_path: Path) -> None:
    demo = read_recording(demo_recording_path())
    short = tmp_path / "short.csv"
    write_recording(short, Recording(demo.q[:20], demo.joint_names, demo.time[:20]))
    both = prepare_bimanual("human_left:sdh8", "human:sdh8", right_input=short)
    assert len(both.left) == len(both.right) == 20
    assert np.allclose(both.time, demo.time[:20])
    assert "first 20 of" in both.left.source


def test_cli_bimanual_render_and_errors(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "both.html"
    argv = ["render", "--left", "human_left:allegro_left", "--right", "human:sdh8"]
    assert main([*argv, "--output", str(out)]) == 0 and out.is_file()
    assert "left: human_left -> allegro_left" in capsys.readouterr().out
    bad = tmp_path / "bad.html"
    for extra, message in (
        (["--left", "human:sdh8"], "needs both --left"),
        (["--left", "human", "--right", "human:sdh8"], "MASTER:SLAVE"),
        ([*argv[1:], "--from", "human"], "--from is for one pair"),
        (["--left-input", "x.csv"], "add --left and --right"),
        ([], "give the pair"),
    ):
        assert main(["render", *extra, "--output", str(bad)]) == 2
        assert message in capsys.readouterr().err
        assert not bad.exists()


def test_bimanual_sink_draws_both_sides_of_a_pair_command(
    pairs: tuple[retarget.Mapping, retarget.Mapping],
) -> None:
    from retarget.teleop.sinks.base import Command
    from retarget.teleop.sinks.pair_base import PairCommand
    from retarget.viewer.sink import BimanualViewerSink

    left, right = pairs
    viewer = BimanualViewer((left.master, left.slave), (right.master, right.slave))
    sink = BimanualViewerSink(viewer, rate=1000.0, threaded=False)
    ql = left.master.origin.copy()
    ql[left.master.joint_names.index("index_mcp")] += 0.7
    qr = right.master.origin.copy()
    qr[right.master.joint_names.index("thumb_mcp")] += 0.5

    def command(m: retarget.Mapping, q: np.ndarray | None, t: float) -> Command:
        slave = m.slave.origin if q is None else m(q)
        return Command(q=slave, t=t, stamp=t, q_master=q, t_master=None, state="live")

    # no master frame yet on one side: nothing drawn
    sink.send(
        PairCommand({"left": command(left, ql, 0.0), "right": command(right, None, 0.0)}, 0.0, 0.0)
    )
    assert sink.updates == 0
    sink.send(
        PairCommand({"left": command(left, ql, 0.1), "right": command(right, qr, 0.1)}, 0.1, 0.1)
    )
    assert sink.updates == 1
    for side, m, q in (("left", left, ql), ("right", right, qr)):
        pair = viewer.pairs[side]
        for path, matrix in pair.frame_transforms(q, m(q)).items():
            assert np.allclose(pair._sent[path], matrix), path
    sink.close()
    assert sink.take_warnings() == []


def test_cli_bimanual_view_counts_the_frames_shown_before_ctrl_c(
    capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    """Ctrl-C during a two-pair live view reports the frames it did show (not 0)."""

    def three_then_interrupted(self: BimanualViewer, left: object, right: object, *a: object,
                               **k: object) -> int:  # fmt: skip
        for pair in self.pairs.values():  # three frames shown on each side, then Ctrl-C
            for _ in range(3):
                pair.stats.add(0.001, 1)
        raise KeyboardInterrupt

    monkeypatch.setattr(BimanualViewer, "play", three_then_interrupted)
    code = main(["view", "--left", "human_left:sdh8", "--right", "human:sdh8"])
    out = capsys.readouterr().out
    assert code == 0
    assert "stopped" in out and "showed 3 frames" in out
