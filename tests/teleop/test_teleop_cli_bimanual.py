"""``retarget teleop --left ... --right ...`` and ``--session FILE.toml``: both hands recorded,
published with their side, and clear errors (exit 2, no partial file)."""

from __future__ import annotations

import json
import threading
import time
from pathlib import Path

import pytest
import zmq

import retarget
from retarget.cli.main import main
from retarget.io.recording import read_recording, split_sides
from retarget.teleop import BimanualLoop, SyntheticSource, TeleopLoop, load_bimanual_file
from retarget.teleop.sinks.pair import PairPublisher


def test_two_hands_from_the_command_line(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    record, inputs = tmp_path / "both.csv", tmp_path / "in.npz"
    code = main(
        [
            "teleop", "--left", "human_left:allegro_left", "--right", "human:sdh8",
            "--source", "synthetic", "--rate", "200", "--duration", "0.5",
            "--record", str(record), "--record-input", str(inputs),
        ]
    )  # fmt: skip
    captured = capsys.readouterr()
    assert code == 0, captured.err
    assert "teleop two hands: left human_left -> allegro_left" in captured.out
    assert "left (human_left -> allegro_left):" in captured.out
    assert "contacts: not measured (sdh8 has no collision geometry)" in captured.out
    assert "left: live" in captured.err  # the live status line of both sides
    sides = split_sides(read_recording(record))
    assert sides["left"].q.shape[1] == 16 and sides["right"].q.shape[1] == 8
    assert len(sides["left"]) == len(sides["right"]) > 50
    stats = json.loads((tmp_path / "both.csv.stats.json").read_text())
    assert stats["bimanual"] and stats["sides"]["left"]["contacts"]["available"] is True
    assert split_sides(read_recording(inputs))["right"].q.shape[1] == 23


def test_an_arm_on_one_side_only(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    record = tmp_path / "both.csv"
    code = main(
        [
            "teleop", "--left", "human_left:sdh8", "--right", "human:sdh8", "--source",
            "synthetic", "--right-arm", "ur5", "--right-pose-source", "synthetic",
            "--right-base", "0", "-0.5", "0", "0", "0", "0.3", "--duration", "0.3",
            "--record", str(record), "--quiet",
        ]
    )  # fmt: skip
    assert code == 0, capsys.readouterr().err
    sides = split_sides(read_recording(record))
    assert sides["left"].q.shape[1] == 8 and sides["right"].q.shape[1] == 6 + 8
    stats = json.loads((tmp_path / "both.csv.stats.json").read_text())["sides"]
    assert stats["left"]["setup"]["arm"] is None and stats["right"]["setup"]["arm"] == "ur5"
    base = stats["right"]["setup"]["base"]
    assert base[1][3] == -0.5 and abs(base[0][1] + 0.29552) < 1e-4  # yaw 0.3 rad


def test_session_file_from_the_command_line(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    session = tmp_path / "s.toml"
    session.write_text(
        'rate = 200\n[left]\nmaster = "human_left"\nslave = "sdh8"\n'
        '[right]\nslave = "sdh8"\nsafe_speed = 0.5\n'
    )
    record = tmp_path / "both.csv"
    code = main(["teleop", "--session", str(session), "--duration", "0.3", "--record",
                 str(record), "--quiet"])  # fmt: skip
    assert code == 0, capsys.readouterr().err
    assert set(split_sides(read_recording(record))) == {"left", "right"}


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (
            ["--left", "human_left", "--right", "human:sdh8"],
            "--left 'human_left': give MASTER:SLAVE",
        ),
        (
            ["--left", "human:sdh8", "--right", "human:sdh8"],
            "--left: the master 'human' is a right hand",
        ),
        (["--left", "human_left:sdh8"], "two hands need both --left MASTER:SLAVE and --right"),
        (
            ["--to", "sdh8", "--left", "human_left:sdh8", "--right", "human:sdh8"],
            "--to is for one hand",
        ),
        ([], "give --to SLAVE (one hand), or --left MASTER:SLAVE and --right MASTER:SLAVE"),
        (
            ["--left", "human_left:sdh8", "--right", "human:sdh8", "--source", "keyboard"],
            "both sides read --source keyboard: only a zmq:// stream",
        ),
        (
            [
                "--left",
                "human_left:sdh8",
                "--right",
                "human:sdh8",
                "--left-base",
                "0",
                "0",
                "0",
                "0",
                "0",
                "nan",
            ],
            "--left-base: give x y z",
        ),
    ],
)
def test_bad_two_hand_options(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], args: list[str], message: str
) -> None:
    record = tmp_path / "both.csv"
    base = ["teleop", "--duration", "0.2", "--record", str(record), "--quiet"]
    if "--source" not in args:
        base += ["--source", "synthetic"]
    assert main([*base, *args]) == 2
    assert message in capsys.readouterr().err
    assert not record.exists() and not (tmp_path / "both.csv.stats.json").exists()


def test_both_hands_are_published_with_their_side() -> None:
    loops = {}
    for side, (master, slave) in {
        "left": ("human_left", "sdh8"),
        "right": ("human", "sdh8"),
    }.items():
        m = retarget.mapping(master, slave)
        loops[side] = TeleopLoop(m, SyntheticSource(m.master), rate=200)
    publisher = PairPublisher("tcp://127.0.0.1:*", loops)
    sub = zmq.Context.instance().socket(zmq.SUB)
    sub.setsockopt(zmq.SUBSCRIBE, b"")
    sub.setsockopt(zmq.LINGER, 0)
    sub.connect(publisher.endpoint)
    loop = BimanualLoop(loops, [publisher])
    runner = threading.Thread(target=loop.run, kwargs={"duration": 1.5, "handle_signals": False})
    runner.start()
    seen: dict[str, dict[str, object]] = {}
    deadline = time.monotonic() + 5
    try:
        while len(seen) < 2 and time.monotonic() < deadline:
            if sub.poll(100):
                message = json.loads(sub.recv())
                seen[message["side"]] = message
    finally:
        runner.join()
        sub.close()
    assert set(seen) == {"left", "right"}
    assert seen["left"]["names"] == list(retarget.load_hand("sdh8").joint_names)
    assert seen["right"]["state"] in ("live", "hold", "safe")


def test_both_pairs_are_drawn_in_one_viewer() -> None:
    from retarget.teleop import BimanualOptions, SessionOptions, build_bimanual
    from retarget.viewer.bimanual import BimanualViewer
    from retarget.viewer.sink import BimanualViewerSink

    options = BimanualOptions(
        left=SessionOptions(slave="allegro_left", master="human_left"),
        right=SessionOptions(slave="sdh8", master="human"),
        rate=100,
    )
    hands = [(h, retarget.load_hand(h)) for h in ("human_left", "allegro_left", "human", "sdh8")]
    loaded = dict(hands)
    viewer = BimanualViewer(
        (loaded["human_left"], loaded["allegro_left"]), (loaded["human"], loaded["sdh8"])
    )  # in memory
    sink = BimanualViewerSink(viewer, rate=1000.0, threaded=False)
    stats = build_bimanual(options, [sink]).run(max_steps=20, handle_signals=False)
    assert sink.updates > 5 and not sink.failed
    assert stats.all_warnings == []


def test_two_hands_pass_the_arm_obstacles_to_each_side(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    base = ["teleop", "--left", "human_left:sdh8", "--right", "human:sdh8", "--source",
            "synthetic", "--arm", "ur5", "--pose-source", "synthetic", "--quiet"]  # fmt: skip
    assert main([*base, "--obstacle", "garbage:spec", "--duration", "0.2"]) == 2
    assert "--obstacle 'garbage:spec': expected plane:AXIS=VALUE" in capsys.readouterr().err
    session = tmp_path / "s.toml"
    session.write_text(
        '[left]\nmaster = "human_left"\nslave = "sdh8"\narm = "ur5"\n'
        'obstacles = ["plane:z=0"]\nself_collision = true\n'
        '[right]\nslave = "sdh8"\narm = "ur5"\nobstacles = "plane:z=0"\n'
    )
    assert main(["teleop", "--session", str(session), "--duration", "0.2", "--quiet"]) == 2
    assert "[right]: 'obstacles' must be a list of strings" in capsys.readouterr().err
    session.write_text(session.read_text().replace('obstacles = "plane:z=0"', 'scene = "t.toml"'))
    options = load_bimanual_file(session)
    assert options.left.obstacles == ("plane:z=0",) and options.left.self_collision is True
    assert options.right.scene == str(tmp_path / "t.toml")  # relative to the session file


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--to", "sdh8", "--left-arm", "ur5"], "--left-arm is for two hands"),
        (
            [
                "--left",
                "human_left:sdh8",
                "--right",
                "human:sdh8",
                "--left-base",
                *["0", "1", "0", "0", "0", "0"],
            ],
            "--left-base places the left arm: give --arm ARM",
        ),
    ],
)
def test_options_a_run_would_ignore_are_refused(
    capsys: pytest.CaptureFixture[str], args: list[str], message: str
) -> None:
    assert main(["teleop", "--source", "synthetic", "--duration", "0.2", "--quiet", *args]) == 2
    err = capsys.readouterr().err
    assert message in err and err.count("\n") == 1


def test_a_session_file_refuses_per_side_flags(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    session = tmp_path / "s.toml"
    session.write_text('[left]\nmaster = "human_left"\nslave = "sdh8"\n[right]\nslave = "sdh8"\n')
    args = ["teleop", "--session", str(session), "--right-source", "synthetic", "--quiet"]
    assert main(args) == 2
    assert "--right-source: with --session each side's settings come from the file" in (
        capsys.readouterr().err
    )


@pytest.mark.parametrize(
    "flags",
    [
        ["--filter", "one-euro"],
        ["--method", "joint"],
        ["--from", "human_left"],
        ["--contact-rate", "0"],
        ["--source", "synthetic"],
        ["--no-pinch"],
        ["--obstacle", "plane:z=0"],
    ],
)
def test_a_session_file_refuses_the_hand_settings_it_gives_per_side(
    flags: list[str], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """A hand setting on the command line would be silently ignored beside --session (each
    side's settings come from the file): it is one error instead."""
    session = tmp_path / "s.toml"
    session.write_text('[left]\nmaster = "human_left"\nslave = "sdh8"\n[right]\nslave = "sdh8"\n')
    assert main(["teleop", "--session", str(session), *flags, "--duration", "0.1", "--quiet"]) == 2
    err = capsys.readouterr().err
    flag = flags[0].replace("--no-", "--")  # named by its positive form
    assert f"{flag}: with --session each side's settings come from the file" in err
    assert err.count("\n") == 1


def test_a_session_file_takes_the_registry_of_the_command_line(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """--registry reaches both sides of a session file (a hand registered there)."""
    from retarget.model.resources import robots_dir

    registry = tmp_path / "reg"
    registry.mkdir()
    for path in robots_dir().glob("sdh8*"):  # the descriptor and the files it names
        (registry / path.name).write_bytes(path.read_bytes())
    text = (registry / "sdh8.toml").read_text(encoding="utf-8")
    (registry / "sdh8.toml").unlink()
    (registry / "my_sdh.toml").write_text(
        text.replace('name = "sdh8"', 'name = "my_sdh"'), encoding="utf-8"
    )
    session = tmp_path / "s.toml"
    session.write_text('[left]\nmaster = "human_left"\nslave = "my_sdh"\n[right]\nslave = "sdh8"\n')
    args = ["teleop", "--session", str(session), "--duration", "0.2", "--quiet"]
    assert main(args) == 2  # the hand is not in the shipped registry
    capsys.readouterr()
    assert main([*args, "--registry", str(registry)]) == 0, capsys.readouterr().err
